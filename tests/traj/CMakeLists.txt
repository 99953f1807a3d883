gps_add_test(traj_marginals_test SOURCES marginals_test.cc LIBS gps::traj)
gps_add_test(traj_policy_kl_test SOURCES policy_kl_test.cc LIBS gps::traj)
gps_add_test(traj_lqr_test SOURCES lqr_test.cc LIBS gps::traj)
gps_add_test(traj_step_size_test SOURCES step_size_test.cc LIBS gps::traj)
