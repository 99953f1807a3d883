# The farm across hosts (LABEL hosts): a coordinator, three worker and a client host as network
# namespaces on a bridge, CURVE keys, faults as nftables drop rules (hosts_test.cc). Needs root,
# iproute2 and nftables (CI runs as root); elsewhere every test is skipped and says why (ctest
# shows it as skipped). The tests share no namespace or port, but they take a minute or more each
# and their measurements mean something only on an otherwise quiet farm: one at a time
# (RESOURCE_LOCK). The undisturbed run is the fixture of the others (its rows are their
# reference); the clean-up test runs last and removes what a killed test process left behind.
find_package(SQLite3 REQUIRED)
add_executable(hosts_test hosts_test.cc)
target_link_libraries(hosts_test PRIVATE SQLite::SQLite3 gps::testing GTest::gtest_main
                                         gps::warnings)
target_compile_definitions(hosts_test PRIVATE
  GPSFARM_BINARY="$<TARGET_FILE:gpsfarm>"
  HOSTS_REFERENCE_ROWS="${CMAKE_CURRENT_BINARY_DIR}/hosts-reference.rows")
add_dependencies(hosts_test gpsfarm)

gtest_add_tests(TARGET hosts_test SOURCES hosts_test.cc TEST_LIST hosts_tests)
set_tests_properties(${hosts_tests} PROPERTIES
  LABELS hosts
  RESOURCE_LOCK hosts
  TIMEOUT 400
  SKIP_REGULAR_EXPRESSION "\\[  SKIPPED \\]"
  FIXTURES_REQUIRED "hosts;hosts_reference")
set_tests_properties(AcrossHosts.UndisturbedRunAcrossHosts PROPERTIES
  FIXTURES_SETUP hosts_reference
  FIXTURES_REQUIRED hosts)
set_tests_properties(HostsCleanup.RemovesTheNamespacesOfDeadTestProcesses PROPERTIES
  FIXTURES_CLEANUP hosts
  FIXTURES_REQUIRED "")
