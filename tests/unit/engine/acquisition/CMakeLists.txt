safetune_add_gtest(engine_acquisition_test
  SOURCES acquisition_network_test.cc history_encoder_test.cc q_function_test.cc
  LIBS safetune_engine)
