# Warnings and sanitizers as INTERFACE targets, linked by every project target.
add_library(safetune_warnings INTERFACE)
# -Wshadow=local is GCC's; clang (the fuzz preset) has no equivalent of that exact level.
target_compile_options(safetune_warnings INTERFACE
  -Wall -Wextra -Wpedantic $<$<CXX_COMPILER_ID:GNU>:-Wshadow=local> -Wnon-virtual-dtor
  -Wno-unused-parameter)

add_library(safetune_sanitizers INTERFACE)
if(SAFETUNE_SANITIZE)
  target_compile_options(safetune_sanitizers INTERFACE
    -fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  target_link_options(safetune_sanitizers INTERFACE -fsanitize=address,undefined)
endif()
# SAFETUNE_FUZZ (tests/fuzz): every library is instrumented for libFuzzer's coverage feedback and
# checked by ASan + UBSan; only the harness executables link libFuzzer itself (its main()).
if(SAFETUNE_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "SAFETUNE_FUZZ needs clang (libFuzzer): use `cmake --preset fuzz`")
  endif()
  target_compile_options(safetune_sanitizers INTERFACE
    -fsanitize=fuzzer-no-link,address,undefined -fno-omit-frame-pointer
    -fno-sanitize-recover=undefined)
  target_link_options(safetune_sanitizers INTERFACE -fsanitize=address,undefined)
endif()
if(SAFETUNE_TSAN)
  target_compile_options(safetune_sanitizers INTERFACE -fsanitize=thread -fno-omit-frame-pointer)
  target_link_options(safetune_sanitizers INTERFACE -fsanitize=thread)
endif()
