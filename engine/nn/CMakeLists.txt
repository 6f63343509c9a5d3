target_sources(safetune_engine PRIVATE
  ${CMAKE_CURRENT_SOURCE_DIR}/adam.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/dense.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/lstm.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/lstm_kernel.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/relu_network.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/serialization.cc)

# The LSTM step kernel is written to be auto-vectorized (see lstm_kernel.h); -fno-trapping-math
# lets GCC vectorize the clamp in its exp. The code never reads floating-point exception flags.
set_source_files_properties(${CMAKE_CURRENT_SOURCE_DIR}/lstm_kernel.cc
  TARGET_DIRECTORY safetune_engine PROPERTIES COMPILE_OPTIONS "-fno-trapping-math")
