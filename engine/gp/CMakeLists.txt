target_sources(safetune_engine PRIVATE
  ${CMAKE_CURRENT_SOURCE_DIR}/gaussian_process.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/grid_predictor.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/hyperparameters.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/kernel.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/marginal_likelihood.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/safe_cholesky.cc)
