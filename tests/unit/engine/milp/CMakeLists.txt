safetune_add_gtest(engine_milp_test
  SOURCES milp_model_test.cc cbc_solver_test.cc relu_encoding_test.cc safe_action_milp_test.cc
          milp_bench_test.cc
  LIBS safetune_engine)
