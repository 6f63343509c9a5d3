# safetune_engine: pure numerics (no I/O, no HTTP, no SQL).
# Each sub-folder owns a CMakeLists.txt that adds its sources with target_sources(); the list of
# sub-folders is fixed here so that work in different areas never edits the same lines.
add_library(safetune_engine STATIC)
target_include_directories(safetune_engine PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(safetune_engine
  PUBLIC Eigen3::Eigen Ceres::ceres nlohmann_json::nlohmann_json PkgConfig::CBC Threads::Threads
  PRIVATE safetune_warnings safetune_sanitizers)

foreach(area common nn gp ensemble acquisition milp safety policy meta eval)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${area}/CMakeLists.txt)
    add_subdirectory(${area})
  endif()
endforeach()
