safetune_add_gtest(models_aircraft_test
  SOURCES
    aircraft_advisor_test.cc
    aircraft_bench_test.cc
    aircraft_decision_test.cc
    aircraft_training_test.cc
    damage_test.cc
    gtm_aero_test.cc
    gtm_eom_test.cc
    gtm_response_test.cc
    gtm_trim_modes_test.cc
    plant_test.cc
  LIBS safetune_models)
