gps_add_test(control_tilt_controller_test SOURCES tilt_controller_test.cc LIBS gps::control)
