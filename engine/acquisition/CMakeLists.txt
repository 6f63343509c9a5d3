target_sources(safetune_engine PRIVATE
  ${CMAKE_CURRENT_SOURCE_DIR}/acquisition_network.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/history_encoder.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/q_function.cc)
