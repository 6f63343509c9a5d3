target_sources(safetune_engine PRIVATE
  ${CMAKE_CURRENT_SOURCE_DIR}/adam.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/dense.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/lstm.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/relu_network.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/serialization.cc)
