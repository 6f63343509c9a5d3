cmake_minimum_required(VERSION 3.25)
project(safetune VERSION 0.1.0 LANGUAGES CXX)

# safetune: a REST service for probabilistically-safe meta-active learning.
# One library per top-level folder (engine -> models -> server), plus the `safetune` executable.
# Every dependency is a Debian 12 package listed in docker/install-deps.sh; no network at configure.

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(SAFETUNE_BUILD_TESTS "Build the unit and integration tests" ON)
option(SAFETUNE_BUILD_BENCHMARKS "Build the Google Benchmark programs under tests/bench" ON)
option(SAFETUNE_SANITIZE "Build with AddressSanitizer and UBSan" OFF)
option(SAFETUNE_TSAN "Build with ThreadSanitizer" OFF)
option(SAFETUNE_FUZZ "Build the libFuzzer harnesses under tests/fuzz (clang; ASan + UBSan)" OFF)
option(SAFETUNE_WERROR "Treat every compiler warning as an error (on in the release preset)" OFF)
# MPI defaults off in the sanitizer trees: OpenMPI's own allocations and progress threads are not
# ASan/TSan-clean (the FanOut paths stay covered there by the simulated-parts unit tests).
if(SAFETUNE_SANITIZE OR SAFETUNE_TSAN OR SAFETUNE_FUZZ)
  set(safetune_mpi_default OFF)
else()
  set(safetune_mpi_default ON)
endif()
option(SAFETUNE_MPI "Fan train and bench out over MPI ranks when an MPI is found (libopenmpi-dev)"
       ${safetune_mpi_default})

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(Ceres 2.1 REQUIRED)
find_package(Boost 1.74 REQUIRED)
find_package(nlohmann_json 3.11 REQUIRED)
find_package(SQLite3 REQUIRED)
find_package(OpenSSL REQUIRED)
find_package(Threads REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(CBC REQUIRED IMPORTED_TARGET cbc)
# dlib (libdlib-dev): the random-forest regressor of the LAL baseline (engine/policy/lal.cc).
# Linked from its static archive (position-independent in Debian's package): the shared
# libdlib19.1 would pull libdlib-data (97 MB of vision models) into the runtime image.
find_package(dlib 19.24 REQUIRED)
# PostgreSQL (libpq, Debian's libpq-dev) is optional: found -> the PostgreSQL backend is built
# (`serve --db postgresql://...`); not found (or SAFETUNE_POSTGRESQL=OFF) -> SQLite only.
option(SAFETUNE_POSTGRESQL "Build the PostgreSQL storage backend when libpq is found" ON)
set(SAFETUNE_HAVE_POSTGRESQL OFF)
if(SAFETUNE_POSTGRESQL)
  pkg_check_modules(LIBPQ IMPORTED_TARGET libpq)
  if(LIBPQ_FOUND)
    set(SAFETUNE_HAVE_POSTGRESQL ON)
  endif()
endif()
message(STATUS "safetune: PostgreSQL backend ${SAFETUNE_HAVE_POSTGRESQL}")
find_library(SAFETUNE_DLIB_STATIC NAMES libdlib.a REQUIRED)
set_target_properties(dlib::dlib PROPERTIES
  IMPORTED_LOCATION_NONE "${SAFETUNE_DLIB_STATIC}" IMPORTED_LOCATION "${SAFETUNE_DLIB_STATIC}"
  IMPORTED_SONAME_NONE "")

# MPI (optional): `mpirun -np K safetune train|bench ...` (server/cli/mpi_runtime.h). Without it
# the build and every command work as on one process.
set(SAFETUNE_HAVE_MPI 0)
if(SAFETUNE_MPI)
  set(MPI_CXX_SKIP_MPICXX ON)  # the C API only (the C++ bindings are deprecated)
  find_package(MPI COMPONENTS CXX)
  if(MPI_CXX_FOUND)
    set(SAFETUNE_HAVE_MPI 1)
  else()
    message(STATUS "MPI not found: train and bench run on one process (apt-get install libopenmpi-dev)")
  endif()
endif()

include(cmake/warnings.cmake)

add_subdirectory(engine)
target_link_libraries(safetune_engine PRIVATE dlib::dlib)
add_subdirectory(models)
add_subdirectory(server)

if(SAFETUNE_FUZZ)
  add_subdirectory(tests/fuzz)
endif()

if(SAFETUNE_BUILD_TESTS)
  enable_testing()
  find_package(GTest 1.12 REQUIRED)
  include(GoogleTest)
  add_subdirectory(tests)
endif()
