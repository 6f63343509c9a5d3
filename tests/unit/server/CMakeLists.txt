set(server_test_sources
  advisor_seam_test.cc
  aircraft_api_test.cc
  api_test.cc
  args_test.cc
  backup_test.cc
  auth_test.cc
  console_test.cc
  crypto_test.cc
  group_commit_test.cc
  faulty_vfs.cc
  health_probe_test.cc
  http_client_test.cc
  http_server_test.cc
  json_input_test.cc
  page_token_test.cc
  pg_store_test.cc
  router_test.cc
  store_test.cc
  suggestions_test.cc
  test_postgres.cc
  text_test.cc
  worker_pool_test.cc)
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/openapi_contract_test.cc)
  list(APPEND server_test_sources openapi_contract_test.cc)
endif()
safetune_add_gtest(server_test SOURCES ${server_test_sources} LIBS safetune_server)
