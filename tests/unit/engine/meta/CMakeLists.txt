safetune_add_gtest(engine_meta_test
  SOURCES dqn_trainer_test.cc replay_buffer_test.cc
  LIBS safetune_engine)
