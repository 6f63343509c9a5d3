safetune_add_gtest(engine_eval_test
  SOURCES metrics_test.cc
  LIBS safetune_engine)
