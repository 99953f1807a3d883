gps_add_test(base_random_test SOURCES random_test.cc LIBS gps::base)
gps_add_test(base_text_test SOURCES text_test.cc LIBS gps::base)
