safetune_add_gtest(engine_nn_test
  SOURCES adam_test.cc dense_test.cc lstm_test.cc relu_network_test.cc serialization_test.cc
  LIBS safetune_engine)
