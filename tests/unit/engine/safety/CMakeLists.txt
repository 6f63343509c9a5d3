safetune_add_gtest(engine_safety_test
  SOURCES normal_test.cc grid_safety_test.cc linearized_chance_test.cc action_limits_test.cc risk_budget_test.cc
  LIBS safetune_engine)
