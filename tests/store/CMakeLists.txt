# The results store (coordinator/store): its writer and reader, crash safety, read-only files.
find_package(SQLite3 REQUIRED)  # the tests read the file through a second, raw connection
gps_add_test(results_store_test SOURCES results_store_test.cc LIBS gps::store SQLite::SQLite3 LABEL unit)
target_compile_definitions(results_store_test PRIVATE GPS_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
gps_add_test(store_crash_test SOURCES store_crash_test.cc LIBS gps::store SQLite::SQLite3 LABEL unit)
gps_add_test(store_read_only_test SOURCES store_read_only_test.cc LIBS gps::store SQLite::SQLite3
             LABEL unit)
