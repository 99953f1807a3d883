# The web dashboard (issue 12): HTTP tests against a real server on loopback in the test process
# (LABEL unit: one process, seconds), and the real-browser test (browser_test.py, LABEL farm): a
# headless Chromium driven by Selenium watches a live `gpsfarm run` of tests/data/dashboard-tiny.yaml.
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)
gps_add_test(dashboard_test SOURCES dashboard_test.cc
  LIBS gps::dashboard gps::store gps::report gps::config PkgConfig::HTTPLIB
       nlohmann_json::nlohmann_json)
