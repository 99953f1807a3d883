# The farm under a real one-node Slurm cluster that the test starts itself (Debian's slurm-wlm and
# munge, as root; skipped with the reason otherwise): the shipped worker batch script as a job
# array under scancel, requeue and a time limit, and `gpsfarm run --launcher slurm` (LABEL slurm).
# One ctest entry, not one per test: the tests share the cluster, which takes seconds to start.
find_package(SQLite3 REQUIRED)
add_executable(slurm_test slurm_test.cc)
target_link_libraries(slurm_test PRIVATE SQLite::SQLite3 gps::testing GTest::gtest_main
                                         gps::warnings)
target_compile_definitions(slurm_test PRIVATE GPSFARM_BINARY="$<TARGET_FILE:gpsfarm>"
  WORKER_SCRIPT="${PROJECT_SOURCE_DIR}/scripts/slurm/gpsfarm-worker.sbatch"
  FARM_GUIDE="${PROJECT_SOURCE_DIR}/docs/farm-guide.md")
add_dependencies(slurm_test gpsfarm)
add_test(NAME slurm_test COMMAND slurm_test)
# Where the cluster cannot run (not root, packages missing) ctest says "Skipped", not "Passed".
set_tests_properties(slurm_test PROPERTIES LABELS slurm TIMEOUT 600
                                           SKIP_REGULAR_EXPRESSION "Slurm cluster unavailable: ")
