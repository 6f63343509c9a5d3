safetune_add_gtest(engine_common_test
  SOURCES json_double_test.cc helpers_test.cc write_file_atomically_test.cc
  LIBS safetune_engine)
