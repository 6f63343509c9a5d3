target_sources(safetune_engine PRIVATE
  ${CMAKE_CURRENT_SOURCE_DIR}/milp_model.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/cbc_solver.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/relu_encoding.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/safe_action_milp.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/milp_bench.cc)
