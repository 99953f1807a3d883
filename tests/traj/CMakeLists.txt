gps_add_test(traj_marginals_test SOURCES marginals_test.cc LIBS gps::traj)
gps_add_test(traj_policy_kl_test SOURCES policy_kl_test.cc LIBS gps::traj)
gps_add_test(traj_lqr_test SOURCES lqr_test.cc LIBS gps::traj)
gps_add_test(traj_step_size_test SOURCES step_size_test.cc LIBS gps::traj gps::schema_defaults)
gps_add_test(traj_c_step_test SOURCES c_step_test.cc LIBS gps::traj gps::schema_defaults)
gps_add_test(traj_allocation_test SOURCES allocation_test.cc LIBS gps::traj gps::schema_defaults)

# Timing of one C-step at the thesis sizes; a program that prints a table, not a test.
if(GPS_BUILD_BENCHMARKS)
  add_executable(traj_c_step_timing c_step_timing.cc)
  target_link_libraries(traj_c_step_timing PRIVATE gps::traj gps::schema_defaults gps::warnings)
endif()
