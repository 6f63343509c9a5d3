# Google Benchmark programs for engine/ (built, never run by ctest). One block per area.

# engine/gp: GP fit, rank-one update and posterior timings (docs/performance/gp.md).
add_executable(engine_gp_bench gp_bench.cc)
target_link_libraries(engine_gp_bench PRIVATE safetune_engine benchmark::benchmark safetune_warnings)

# engine/nn + engine/acquisition: encoder + Q, backward, Adam, MLP timings (docs/performance/nn.md).
add_executable(engine_nn_bench nn_bench.cc)
target_link_libraries(engine_nn_bench PRIVATE safetune_engine benchmark::benchmark safetune_warnings)

# engine/ensemble: bootstrapped-ensemble fit (LM vs Adam), predict + Jacobian, linearization
# (docs/performance/ensemble.md).
add_executable(engine_ensemble_bench ensemble_bench.cc)
target_link_libraries(engine_ensemble_bench PRIVATE safetune_engine benchmark::benchmark
                      safetune_warnings)
