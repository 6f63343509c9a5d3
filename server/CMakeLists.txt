# safetune_server: HTTP (Beast), routing, validation, auth, SQLite persistence, the CLI.
# The `safetune` executable is a thin main over this library, which the tests link too.
add_library(safetune_server STATIC)
# The trained artifacts the executable loads by default (the image overrides it at configure time).
set(SAFETUNE_MODELS_DIR "${PROJECT_SOURCE_DIR}/models" CACHE PATH "directory of the shipped trained models")
target_include_directories(safetune_server PUBLIC ${PROJECT_SOURCE_DIR})
target_compile_definitions(safetune_server PRIVATE
  SAFETUNE_VERSION="${PROJECT_VERSION}"
  SAFETUNE_MODELS_DIR="${SAFETUNE_MODELS_DIR}")
target_link_libraries(safetune_server
  PUBLIC safetune_models Boost::headers SQLite::SQLite3 OpenSSL::SSL OpenSSL::Crypto Threads::Threads
  PRIVATE safetune_warnings safetune_sanitizers)

include(${PROJECT_SOURCE_DIR}/cmake/embed_migrations.cmake)
safetune_embed_migrations(${CMAKE_CURRENT_BINARY_DIR}/generated/migrations_embedded.cc)
include(${PROJECT_SOURCE_DIR}/cmake/embed_ui_assets.cmake)
safetune_embed_ui_assets(${CMAKE_CURRENT_BINARY_DIR}/generated/ui_assets_embedded.cc)

target_sources(safetune_server PRIVATE
  ${CMAKE_CURRENT_BINARY_DIR}/generated/migrations_embedded.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/api/access_recorder.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/api/api.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/api/api_types.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/api/dto.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/api/json_input.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/api/metrics.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/api/observation_routes.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/api/ops_routes.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/api/rate_limits.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/api/page_token.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/api/replay_routes.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/api/request_params.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/api/router.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/api/scope.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/api/session_routes.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/api/suggestion_routes.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/api/text.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/cli/args.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/cli/commands.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/cli/dataset_flags.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/cli/migrate_command.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/cli/mpi_runtime.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/cli/serve_command.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/cli/token_command.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/cli/token_issuer.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/http/http_client.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/http/server.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/log.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/service/advisor_registry.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/service/ask_service.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/service/crypto.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/service/domain_error.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/service/session_service.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/service/utc_time.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/store/backup.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/store/database.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/store/group_commit.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/store/health_probe.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/store/migrations.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/store/repository.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/store/sql.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/store/sqlite.cc
)
# The PostgreSQL driver (server/store/postgres.cc), when libpq is found (SAFETUNE_POSTGRESQL in
# the top-level CMakeLists.txt); without it `--db postgresql://...` says it is not compiled in.
if(SAFETUNE_HAVE_POSTGRESQL)
  target_sources(safetune_server PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/store/postgres.cc)
  target_compile_definitions(safetune_server PRIVATE SAFETUNE_HAVE_POSTGRESQL=1)
  target_link_libraries(safetune_server PRIVATE PkgConfig::LIBPQ)
endif()
# The clinician's console (server/ui): the embedded assets and their routes.
target_sources(safetune_server PRIVATE
  ${CMAKE_CURRENT_BINARY_DIR}/generated/ui_assets_embedded.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/ui/assets.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/ui/console_routes.cc
)
# Each command of the CLI lives in its own file; areas append theirs here (one line each).
target_sources(safetune_server PRIVATE
  ${CMAKE_CURRENT_SOURCE_DIR}/cli/replay_command.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/cli/sim_aircraft_command.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/cli/bench_milp_command.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/cli/train_lal_command.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/cli/train_command.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/cli/bench_admets_command.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/cli/bench_aircraft_command.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/cli/backup_command.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/cli/sim_flags.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/cli/sim_fly_command.cc
)

# MPI stays inside mpi_runtime.cc: only it includes <mpi.h>.
set_source_files_properties(${CMAKE_CURRENT_SOURCE_DIR}/cli/mpi_runtime.cc PROPERTIES
  COMPILE_DEFINITIONS SAFETUNE_HAVE_MPI=${SAFETUNE_HAVE_MPI})
if(SAFETUNE_HAVE_MPI)
  target_link_libraries(safetune_server PRIVATE MPI::MPI_CXX)
endif()

add_executable(safetune ${CMAKE_CURRENT_SOURCE_DIR}/main.cc)
target_link_libraries(safetune PRIVATE safetune_server safetune_warnings safetune_sanitizers)
set_target_properties(safetune PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR})
