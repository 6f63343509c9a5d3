# Model-type benchmarks (Google Benchmark); built, never run by ctest.
add_executable(models_aircraft_bench ${CMAKE_CURRENT_SOURCE_DIR}/aircraft_bench.cc)
target_link_libraries(models_aircraft_bench PRIVATE safetune_models benchmark::benchmark
                      safetune_warnings)
