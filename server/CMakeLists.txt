# safetune_server: HTTP (Beast), routing, validation, auth, SQLite persistence, the CLI.
# The `safetune` executable is a thin main over this library, which the tests link too.
add_library(safetune_server STATIC)
target_include_directories(safetune_server PUBLIC ${PROJECT_SOURCE_DIR})
target_compile_definitions(safetune_server PRIVATE
  SAFETUNE_VERSION="${PROJECT_VERSION}"
  SAFETUNE_MIGRATIONS_DIR="${PROJECT_SOURCE_DIR}/migrations")
target_link_libraries(safetune_server
  PUBLIC safetune_models Boost::headers SQLite::SQLite3 OpenSSL::Crypto Threads::Threads
  PRIVATE safetune_warnings safetune_sanitizers)

target_sources(safetune_server PRIVATE
  ${CMAKE_CURRENT_SOURCE_DIR}/cli/args.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/cli/commands.cc
)
# Each command of the CLI lives in its own file; areas append theirs here (one line each).
target_sources(safetune_server PRIVATE
)

add_executable(safetune ${CMAKE_CURRENT_SOURCE_DIR}/main.cc)
target_link_libraries(safetune PRIVATE safetune_server safetune_warnings safetune_sanitizers)
set_target_properties(safetune PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR})
