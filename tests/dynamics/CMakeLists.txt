gps_add_test(dynamics_gmm_test SOURCES gmm_test.cc LIBS gps::dynamics)
