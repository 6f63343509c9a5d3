# safetune_models: the model types (ADMETS, aircraft): domain logic, simulators, trained artifacts.
# Knows nothing of HTTP or SQL. Each model type's folder adds its sources with target_sources().
add_library(safetune_models STATIC)
target_include_directories(safetune_models PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(safetune_models
  PUBLIC safetune_engine
  PRIVATE safetune_warnings safetune_sanitizers OpenSSL::Crypto)

target_sources(safetune_models PRIVATE
  ${CMAKE_CURRENT_SOURCE_DIR}/advisor.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/model_type.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/sha256.cc)

foreach(area admets aircraft)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${area}/CMakeLists.txt)
    add_subdirectory(${area})
  endif()
endforeach()
