# `gpsfarm run` with real processes (the gpsfarm binary as a child, its coordinator and workers its
# children) on tiny sweeps (LABEL farm).
find_package(SQLite3 REQUIRED)
gps_add_test(embedded_run_test SOURCES run_process_test.cc LIBS SQLite::SQLite3 LABEL farm)
target_compile_definitions(embedded_run_test PRIVATE GPSFARM_BINARY="$<TARGET_FILE:gpsfarm>")
add_dependencies(embedded_run_test gpsfarm)
