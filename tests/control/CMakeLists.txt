gps_add_test(control_tilt_controller_test SOURCES tilt_controller_test.cc LIBS gps::control)
gps_add_test(control_demonstration_test SOURCES demonstration_test.cc LIBS gps::control gps::schema_defaults)
# Study program (prints a table; not run by ctest). It samples sub-policies exactly as
# worker/mdgps does, through mdgps's sampler, with the schema's defaults (gps::schema_defaults).
add_executable(control_subpolicy_study subpolicy_study.cc)
target_link_libraries(control_subpolicy_study PRIVATE gps::control gps::schema_defaults gps::warnings)
