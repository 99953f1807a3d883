# The web dashboard: HTTP tests against a real server on loopback in the test process
# (LABEL unit: one process, seconds), its command lines with the real binary, and the real-browser
# tests (LABEL farm): a headless Chromium driven by Selenium watches a live `gpsfarm run` of
# tests/data/dashboard-tiny.yaml (browser_test.py) and switches the figures' x-axis
# (browser_x_axis_test.py).
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)
gps_add_test(dashboard_test SOURCES dashboard_test.cc
  LIBS gps::dashboard gps::store gps::report gps::report_input gps::config PkgConfig::HTTPLIB
       nlohmann_json::nlohmann_json)

# The command lines with the real binary (LABEL farm: child processes).
gps_add_test(dashboard_command_test SOURCES dashboard_command_test.cc
  LIBS gps::store PkgConfig::HTTPLIB nlohmann_json::nlohmann_json LABEL farm)
target_compile_definitions(dashboard_command_test PRIVATE GPSFARM_BINARY="$<TARGET_FILE:gpsfarm>")
add_dependencies(dashboard_command_test gpsfarm)

# Debian's own interpreter first: python3-selenium is installed for it (a pyenv or venv python3
# earlier on PATH would not have it).
find_program(GPS_BROWSER_TEST_PYTHON python3 PATHS /usr/bin NO_DEFAULT_PATH)
if(NOT GPS_BROWSER_TEST_PYTHON)
  find_program(GPS_BROWSER_TEST_PYTHON python3 REQUIRED)
endif()
add_test(NAME dashboard_browser_test
         COMMAND ${GPS_BROWSER_TEST_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/browser_test.py
                 $<TARGET_FILE:gpsfarm> ${CMAKE_SOURCE_DIR}/tests/data/dashboard-tiny.yaml
                 ${CMAKE_CURRENT_BINARY_DIR}/browser_test_output)
# Exit 77: Chromium is not installed (the only reason to skip; install-deps.sh installs it).
set_tests_properties(dashboard_browser_test PROPERTIES LABELS farm SKIP_RETURN_CODE 77 TIMEOUT 600)
# The x-axis selector (iteration | environment rollouts per run) on the figures of a store with one
# MD-GPS and one BC job of tests/data/dashboard-baselines-tiny.yaml, run to the end first.
add_test(NAME dashboard_browser_x_axis_test
         COMMAND ${GPS_BROWSER_TEST_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/browser_x_axis_test.py
                 $<TARGET_FILE:gpsfarm> ${CMAKE_SOURCE_DIR}/tests/data/dashboard-baselines-tiny.yaml
                 ${CMAKE_CURRENT_BINARY_DIR}/browser_x_axis_test_output)
set_tests_properties(dashboard_browser_x_axis_test PROPERTIES LABELS farm SKIP_RETURN_CODE 77
                     TIMEOUT 300)

# Thousands of hostile requests against the real `gpsfarm dashboard` and `gpsfarm coordinator
# --http` processes (LABEL farm: child processes), with a normal client served meanwhile.
gps_add_test(hostile_http_test SOURCES hostile_http_test.cc
  LIBS gps::store gps::base nlohmann_json::nlohmann_json LABEL farm)
target_compile_definitions(hostile_http_test PRIVATE GPSFARM_BINARY="$<TARGET_FILE:gpsfarm>")
add_dependencies(hostile_http_test gpsfarm)
# GCC 12 warns -Wrestrict inside libstdc++'s std::string concatenation at -O3 here, a known false
# positive of that compiler (nothing in the test's code overlaps); -DGPS_WERROR=ON would fail on it.
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
  target_compile_options(hostile_http_test PRIVATE -Wno-restrict)
endif()
