# The job scheduler (coordinator/scheduler), alone and restored from a store.
find_package(SQLite3 REQUIRED)
gps_add_test(job_scheduler_test SOURCES job_scheduler_test.cc LIBS gps::scheduler LABEL unit)
gps_add_test(store_scheduler_test SOURCES store_scheduler_test.cc
             LIBS gps::store gps::scheduler SQLite::SQLite3 LABEL unit)
target_include_directories(store_scheduler_test PRIVATE ${PROJECT_SOURCE_DIR}/tests/store)
