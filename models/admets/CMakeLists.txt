target_sources(safetune_models PRIVATE
  ${CMAKE_CURRENT_SOURCE_DIR}/admets_model_type.cc)
