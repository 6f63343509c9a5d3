# Warnings and sanitizers as INTERFACE targets, linked by every project target.
add_library(safetune_warnings INTERFACE)
# -Wshadow=local is GCC's; clang (the fuzz preset) has no equivalent of that exact level.
target_compile_options(safetune_warnings INTERFACE
  -Wall -Wextra -Wpedantic $<$<CXX_COMPILER_ID:GNU>:-Wshadow=local> -Wnon-virtual-dtor
  -Wno-unused-parameter)
# GCC 12 only (Debian 12's compiler): its -Wrestrict fires inside libstdc++ on
# `"literal" + std::string&&` (operator+ inlines basic_string::insert at 0, and the middle end
# then "sees" a memcpy of 2^63 bytes that may overlap). A known false positive (GCC bugs 105329
# and 105651, fixed after 12.2); seven product files hit it. No other warning is turned off.
target_compile_options(safetune_warnings INTERFACE
  $<$<AND:$<CXX_COMPILER_ID:GNU>,$<VERSION_GREATER_EQUAL:$<CXX_COMPILER_VERSION>,12>,$<VERSION_LESS:$<CXX_COMPILER_VERSION>,13>>:-Wno-restrict>)
# SAFETUNE_WERROR (the release preset, which CI uses, turns it on): every warning is an error.
if(SAFETUNE_WERROR)
  target_compile_options(safetune_warnings INTERFACE -Werror)
endif()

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
