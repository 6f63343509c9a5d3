safetune_add_gtest(engine_nn_test
  SOURCES relu_network_test.cc
  LIBS safetune_engine)
