safetune_add_gtest(engine_ensemble_test
  SOURCES ensemble_test.cc linearized_dynamics_test.cc member_network_test.cc
          member_training_test.cc
  LIBS safetune_engine)
