target_sources(safetune_engine PRIVATE
  ${CMAKE_CURRENT_SOURCE_DIR}/json_double.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/write_file_atomically.cc)
