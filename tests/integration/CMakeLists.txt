# Integration tests: each script starts its own `safetune serve` on 127.0.0.1:0 (the kernel picks
# a free port; the script reads it from the "listening" log line) over its own temporary
# database, so they run in parallel under `ctest -j` without port or file clashes.
# Needs curl, jq, the sqlite3 and openssl CLIs (docker/install-deps.sh).
set(safetune_integration_tests
  sessions
  observations
  errors
  auth
  ops
  crash
  suggestions
  bench_cli
  train_aircraft_cli
  hostile
  backup
  ops_flood
  storage_readonly
  storage_full
  tls
  connections
  tokens
  declared_safe
  aircraft
  fly
  mpi
  replicas)

# Under a sanitizer (the `sanitize`, `asan` and `tsan` presets) the server runs several times slower
# (docs/testing.md), so each script gets more time.
set(safetune_integration_timeout 180)
if(SAFETUNE_SANITIZE OR SAFETUNE_FUZZ OR SAFETUNE_TSAN)
  set(safetune_integration_timeout 900)
endif()

foreach(name IN LISTS safetune_integration_tests)
  add_test(NAME integration_${name}
           COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/${name}.sh $<TARGET_FILE:safetune>)
  set_tests_properties(integration_${name} PROPERTIES
    TIMEOUT ${safetune_integration_timeout}
    # A missing curl / jq / sqlite3 exits 2 with a message, and that is a failure, not a skip:
    # the suite must not pass on a machine that cannot run it. 77 (lib.sh `skip`) is a skip:
    # the shared data is absent (bench_cli), or root is needed (storage_readonly, storage_full:
    # chattr +i, mount -t tmpfs; the same faults are covered without root by the unit tests'
    # injecting VFS, ApiStorageFaultTest).
    SKIP_RETURN_CODE 77
    # lib.sh's shared_data_path falls back to this when SAFETUNE_SHARED_DIR is not set.
    ENVIRONMENT "SAFETUNE_SHARED_DIR_DEFAULT=${SAFETUNE_SHARED_DIR}"
    LABELS integration)
endforeach()

# mpi.sh skips when the build has no MPI (SAFETUNE_MPI, find_package(MPI) in CMakeLists.txt).
set_property(TEST integration_mpi APPEND PROPERTY ENVIRONMENT "SAFETUNE_HAVE_MPI=${SAFETUNE_HAVE_MPI}")

# aircraft.sh again with the shipped trained network flying (POLICY=meta): meta over HTTP,
# its artifact hash in the provenance, the restart reproducing its suggestion.
add_test(NAME integration_aircraft_meta
         COMMAND env POLICY=meta bash ${CMAKE_CURRENT_SOURCE_DIR}/aircraft.sh $<TARGET_FILE:safetune>)
set_tests_properties(integration_aircraft_meta PROPERTIES
  TIMEOUT 240 SKIP_RETURN_CODE 77 LABELS integration
  ENVIRONMENT "SAFETUNE_SHARED_DIR_DEFAULT=${SAFETUNE_SHARED_DIR}")

# Under a sanitizer the two aircraft flights fly 10 decisions instead of 30 (each ask is ~10x
# slower there: 110 s a script against 61 s in release, the suite's two longest). Every path the
# sanitizers check is reached in 10: the excitation, the validation refusals, the asks and
# tells, the idempotent repeat (decision 1), the kill -9 restart (decision D/2) and the corrupt
# network; the release run keeps the 30-decision flight and its checks on every suggestion.
if(SAFETUNE_SANITIZE OR SAFETUNE_FUZZ OR SAFETUNE_TSAN)
  set_property(TEST integration_aircraft integration_aircraft_meta APPEND PROPERTY
               ENVIRONMENT "DECISIONS=10")
endif()

# api/openapi.yaml as an OpenAPI linter sees it (the router contract test checks only the
# routes): strict YAML, and only known keywords in every Schema Object. python3-yaml.
add_test(NAME openapi_lint
         COMMAND python3 ${CMAKE_CURRENT_SOURCE_DIR}/openapi_lint.py
                 ${PROJECT_SOURCE_DIR}/api/openapi.yaml)
set_tests_properties(openapi_lint PROPERTIES TIMEOUT 60 LABELS contract)

# The clinician's console in headless Chromium (console.sh, console_browser.py: chromium,
# chromium-driver, python3-selenium from docker/install-deps.sh). Skips (77) only when chromium
# is not installed. Its screenshots (desktop and narrow) are kept under the build tree.
add_test(NAME browser_console
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/console.sh $<TARGET_FILE:safetune>)
set_tests_properties(browser_console PROPERTIES
  TIMEOUT 240
  SKIP_RETURN_CODE 77
  ENVIRONMENT "SAFETUNE_UI_ARTIFACTS=${PROJECT_BINARY_DIR}/test-artifacts/console"
  LABELS browser)
