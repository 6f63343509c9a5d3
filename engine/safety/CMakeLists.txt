target_sources(safetune_engine PRIVATE
  ${CMAKE_CURRENT_SOURCE_DIR}/normal.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/grid_safety.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/action_limits.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/linearized_chance.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/risk_budget.cc)
