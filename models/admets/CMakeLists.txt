target_sources(safetune_models PRIVATE
  ${CMAKE_CURRENT_SOURCE_DIR}/admets_advisor.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/admets_bench.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/admets_model_type.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/admets_policies.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/admets_replay.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/admets_surrogate.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/admets_training.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/dataset.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/lal_training.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/metabo_prior.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/rat_twin.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/svg_figures.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/synthetic_rat.cc)
