# Tests of the `gpsfarm` binary as a user runs it (real child processes).
gps_add_test(cli_fly_test SOURCES fly_test.cc LIBS gps::sim)
target_compile_definitions(cli_fly_test PRIVATE GPSFARM_BINARY="$<TARGET_FILE:gpsfarm>")
add_dependencies(cli_fly_test gpsfarm)
gps_add_test(cli_sweep_test SOURCES sweep_test.cc)
target_compile_definitions(cli_sweep_test PRIVATE GPSFARM_BINARY="$<TARGET_FILE:gpsfarm>"
                                                 GPS_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(cli_sweep_test gpsfarm)
gps_add_test(cli_train_test SOURCES train_test.cc)
target_compile_definitions(cli_train_test PRIVATE GPSFARM_BINARY="$<TARGET_FILE:gpsfarm>"
                                                  GPS_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(cli_train_test gpsfarm)
gps_add_test(cli_report_test SOURCES report_test.cc LIBS gps::store gps::config)
target_compile_definitions(cli_report_test PRIVATE GPSFARM_BINARY="$<TARGET_FILE:gpsfarm>")
add_dependencies(cli_report_test gpsfarm)
# Untrusted sweep files through every command that reads them.
gps_add_test(cli_untrusted_input_test SOURCES untrusted_input_test.cc)
target_compile_definitions(cli_untrusted_input_test PRIVATE GPSFARM_BINARY="$<TARGET_FILE:gpsfarm>")
add_dependencies(cli_untrusted_input_test gpsfarm)
