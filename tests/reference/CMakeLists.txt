# Differential tests: gpsfarm's numerical pieces held to the outputs of the public reference
# implementation (cbfinn/gps) on identical inputs, recorded in tests/data/reference (see its
# README for how the data was produced).
set(GPS_REFERENCE_DATA_DIR "${PROJECT_SOURCE_DIR}/tests/data/reference")

function(gps_add_reference_test name)
  gps_add_test(${name} ${ARGN})
  target_link_libraries(${name} PRIVATE nlohmann_json::nlohmann_json)
  target_compile_definitions(${name} PRIVATE GPS_REFERENCE_DATA_DIR="${GPS_REFERENCE_DATA_DIR}")
endfunction()

gps_add_reference_test(reference_dynamics_test SOURCES dynamics_test.cc LIBS gps::schema_defaults gps::dynamics)
gps_add_reference_test(reference_policy_fit_test SOURCES policy_fit_test.cc LIBS gps::schema_defaults gps::dynamics)
gps_add_reference_test(reference_c_step_test SOURCES c_step_test.cc LIBS gps::schema_defaults gps::traj)
gps_add_reference_test(reference_step_size_test SOURCES step_size_test.cc LIBS gps::schema_defaults gps::mdgps gps::traj)
gps_add_reference_test(reference_s_step_test SOURCES s_step_test.cc LIBS gps::schema_defaults gps::mdgps gps::policy
                                                                    gps::traj)

# A tool that exports a run's inputs (conditions, initial sub-policies, pre-training data, noise,
# networks) as .npy files, to drive another implementation from the same start. Built, never run
# by ctest.
add_executable(export_run_inputs export_run_inputs.cc)
target_link_libraries(export_run_inputs PRIVATE gps::warnings gps::mdgps gps::config gps::policy
                                                gps::control gps::proto)
