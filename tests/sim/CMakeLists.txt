gps_add_test(sim_quadcopter_test SOURCES quadcopter_test.cc LIBS gps::sim gps::base)
gps_add_test(sim_rotor_quadcopter_test SOURCES rotor_quadcopter_test.cc LIBS gps::sim gps::base)
gps_add_test(sim_rotor_tracking_test SOURCES rotor_tracking_test.cc LIBS gps::sim gps::control)
