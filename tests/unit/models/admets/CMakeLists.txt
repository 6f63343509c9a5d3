safetune_add_gtest(models_admets_test
  SOURCES admets_model_type_test.cc dataset_test.cc synthetic_rat_test.cc rat_twin_test.cc admets_replay_test.cc lal_training_test.cc admets_bench_test.cc svg_figures_test.cc safety_calibration_test.cc declared_safe_property_test.cc
  LIBS safetune_models)
