gps_add_test(sim_quadcopter_test SOURCES quadcopter_test.cc LIBS gps::sim gps::base)
