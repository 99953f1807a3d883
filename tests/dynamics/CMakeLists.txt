gps_add_test(dynamics_gmm_test SOURCES gmm_test.cc LIBS gps::dynamics)
gps_add_test(dynamics_fit_test SOURCES dynamics_fit_test.cc LIBS gps::dynamics)
gps_add_test(dynamics_policy_fit_test SOURCES policy_fit_test.cc LIBS gps::dynamics)
