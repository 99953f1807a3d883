gps_add_test(control_tilt_controller_test SOURCES tilt_controller_test.cc LIBS gps::control)
gps_add_test(control_demonstration_test SOURCES demonstration_test.cc LIBS gps::control)
# Study program (prints a table; not run by ctest). It samples sub-policies exactly as
# worker/mdgps does, through mdgps's sampler, compiled in directly so that the study depends only
# on gps::control (the sampler needs base, sim and traj alone).
add_executable(control_subpolicy_study subpolicy_study.cc
  ${PROJECT_SOURCE_DIR}/worker/mdgps/src/sampler.cc)
target_include_directories(control_subpolicy_study PRIVATE ${PROJECT_SOURCE_DIR}/worker/mdgps/include)
target_link_libraries(control_subpolicy_study PRIVATE gps::control gps::warnings)
