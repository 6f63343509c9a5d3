# libFuzzer harnesses (SAFETUNE_FUZZ=ON, clang: `cmake --preset fuzz`). The libraries they link
# are instrumented by safetune_sanitizers (cmake/warnings.cmake: fuzzer-no-link + ASan + UBSan);
# each harness adds libFuzzer's main. Run them with tests/fuzz/smoke.sh BUILD_DIR, seeds in
# tests/fuzz/corpus/<harness>/. The binaries land in the build directory's top level.
function(safetune_add_fuzzer name)
  cmake_parse_arguments(ARG "" "" "LIBS" ${ARGN})
  add_executable(${name} ${CMAKE_CURRENT_SOURCE_DIR}/${name}.cc)
  target_link_libraries(${name} PRIVATE ${ARG_LIBS} safetune_warnings)
  target_compile_options(${name} PRIVATE
    -fsanitize=fuzzer,address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  target_link_options(${name} PRIVATE -fsanitize=fuzzer,address,undefined)
  set_target_properties(${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR})
endfunction()

safetune_add_fuzzer(fuzz_api_handle LIBS safetune_server)
safetune_add_fuzzer(fuzz_json_validation LIBS safetune_server)
safetune_add_fuzzer(fuzz_dataset_csv LIBS safetune_models)
safetune_add_fuzzer(fuzz_page_token LIBS safetune_server)
