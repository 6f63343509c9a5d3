target_sources(safetune_engine PRIVATE
  ${CMAKE_CURRENT_SOURCE_DIR}/metrics.cc)
