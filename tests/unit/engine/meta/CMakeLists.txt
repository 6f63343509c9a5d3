safetune_add_gtest(engine_meta_test
  SOURCES meta_policy_test.cc dqn_trainer_test.cc admets_training_test.cc fan_out_test.cc
  LIBS safetune_models)
