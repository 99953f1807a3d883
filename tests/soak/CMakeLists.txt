# The soak test: the real `gpsfarm` binary as a coordinator, four workers and
# clients under seeded random SIGKILLs, cancels and a nearly full disk (LABEL soak). The CI form
# runs for 75 s; `GPS_SOAK_SECONDS=1200 build/tests/soak/farm_soak_test` is the 20-minute run.
find_package(SQLite3 REQUIRED)
add_executable(farm_soak_test soak_test.cc)
target_link_libraries(farm_soak_test PRIVATE gps::config SQLite::SQLite3 gps::testing
                                             GTest::gtest_main gps::warnings)
target_compile_definitions(farm_soak_test PRIVATE GPSFARM_BINARY="$<TARGET_FILE:gpsfarm>")
add_dependencies(farm_soak_test gpsfarm)
# The disturbed phase, the settling and the undisturbed reference run: about 2 minutes in CI.
gtest_discover_tests(farm_soak_test PROPERTIES LABELS soak TIMEOUT 900 DISCOVERY_TIMEOUT 120)
