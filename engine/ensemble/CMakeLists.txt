target_sources(safetune_engine PRIVATE
  ${CMAKE_CURRENT_SOURCE_DIR}/ensemble.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/linearized_dynamics.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/member_network.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/member_training.cc)
