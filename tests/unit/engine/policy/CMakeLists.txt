safetune_add_gtest(engine_policy_test
  SOURCES
    baselines_test.cc
    grid_safe_set_test.cc
    lal_test.cc
    metabo_test.cc
    meta_policy_test.cc
  LIBS safetune_engine)
