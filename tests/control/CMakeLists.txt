gps_add_test(control_tilt_controller_test SOURCES tilt_controller_test.cc LIBS gps::control)
gps_add_test(control_demonstration_test SOURCES demonstration_test.cc LIBS gps::control)
