# Warnings and sanitizers as INTERFACE targets, linked by every project target.
add_library(safetune_warnings INTERFACE)
target_compile_options(safetune_warnings INTERFACE
  -Wall -Wextra -Wpedantic -Wshadow=local -Wnon-virtual-dtor -Wno-unused-parameter)

add_library(safetune_sanitizers INTERFACE)
if(SAFETUNE_SANITIZE)
  target_compile_options(safetune_sanitizers INTERFACE
    -fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  target_link_options(safetune_sanitizers INTERFACE -fsanitize=address,undefined)
endif()
if(SAFETUNE_TSAN)
  target_compile_options(safetune_sanitizers INTERFACE -fsanitize=thread -fno-omit-frame-pointer)
  target_link_options(safetune_sanitizers INTERFACE -fsanitize=thread)
endif()
