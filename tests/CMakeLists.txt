# Tests mirror the source tree: unit/ (GoogleTest), integration/ (a real server driven by curl and
# jq), bench/ (Google Benchmark and load scripts; built, never run by ctest).

# Where the read-only shared data lives (../shared beside the checkout; CI lays it there too).
set(SAFETUNE_SHARED_DIR "${PROJECT_SOURCE_DIR}/../shared" CACHE PATH "The shared/ folder")

# safetune_add_gtest(NAME SOURCES ... [LIBS ...])
# One executable per area keeps the build short; tests are discovered at test time (PRE_TEST).
function(safetune_add_gtest name)
  cmake_parse_arguments(ARG "" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE ${ARG_LIBS} GTest::gtest GTest::gmock GTest::gtest_main
                        safetune_warnings safetune_sanitizers)
  target_compile_definitions(${name} PRIVATE
    SAFETUNE_SHARED_DIR="${SAFETUNE_SHARED_DIR}" SAFETUNE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  gtest_discover_tests(${name} DISCOVERY_MODE PRE_TEST DISCOVERY_TIMEOUT 60)
endfunction()

# Every area is listed and must exist: a test folder that vanished fails configure instead of
# silently dropping its tests.
foreach(area engine/common engine/nn engine/gp engine/ensemble engine/acquisition engine/milp
             engine/safety engine/policy engine/meta engine/eval
             models/admets models/aircraft server)
  add_subdirectory(unit/${area})
endforeach()

add_subdirectory(integration)

if(SAFETUNE_BUILD_BENCHMARKS)
  find_package(benchmark REQUIRED)
  foreach(area engine models server)
    if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/bench/${area}/CMakeLists.txt)
      add_subdirectory(bench/${area})
    endif()
  endforeach()
endif()

# The house format (.clang-format): every .h/.cc under engine/, models/, server/, tests/.
# Skips (77) where clang-format is absent; docker/install-deps.sh installs it.
add_test(NAME format_check
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/format_check.sh ${PROJECT_SOURCE_DIR})
set_tests_properties(format_check PROPERTIES TIMEOUT 120 SKIP_RETURN_CODE 77 LABELS style)
