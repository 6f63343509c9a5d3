target_sources(safetune_models PRIVATE
  ${CMAKE_CURRENT_SOURCE_DIR}/aircraft_advisor.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/aircraft_bench.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/aircraft_decision.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/aircraft_model_type.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/aircraft_training.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/damage.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/gtm_aero.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/gtm_data.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/gtm_simulator.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/learning_frame.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/linear_747.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/modes.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/plant.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/safety_sphere.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/sim_json.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/trim.cc)
