safetune_add_gtest(engine_gp_test
  SOURCES
    gaussian_process_test.cc
    gp_fit_test.cc
    gp_json_test.cc
    gp_rats_test.cc
    grid_predictor_test.cc
    kernel_test.cc
    marginal_likelihood_test.cc
    safe_cholesky_test.cc
  LIBS safetune_engine)
