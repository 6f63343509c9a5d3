#!/usr/bin/env bash
# The one list of Debian 12 packages safetune needs to build, test and benchmark.
# Used by the README, .ci/run and docker/Dockerfile. Run as root (or through sudo).
#   docker/install-deps.sh          build + test + benchmark packages (with the browser test's)
#   docker/install-deps.sh --build     the same without the browser test's (chromium is ~300 MB)
#   docker/install-deps.sh --runtime   only what the safetune binary needs at run time
set -euo pipefail

# libopenmpi3 + openmpi-bin: `mpirun -np K safetune train|bench` (a build with MPI links libmpi).
runtime_packages=(
  libceres3 libsqlite3-0 libssl3 coinor-libcbc3 liblapack3 ca-certificates curl
  libopenmpi3 openmpi-bin libpq5
)
build_packages=(
  build-essential cmake ninja-build pkg-config git
  libeigen3-dev libceres-dev libboost-dev nlohmann-json3-dev libsqlite3-dev libssl-dev
  coinor-libcbc-dev libdlib-dev libopenmpi-dev openmpi-bin
  libgtest-dev libgmock-dev libbenchmark-dev
  clang libclang-rt-14-dev clang-format
  curl jq sqlite3 openssl glpk-utils wrk python3 python3-yaml
  libpq-dev postgresql-15
)
# postgresql-15 is a test dependency: the PostgreSQL tests start their own throwaway server
# (tests/test_postgres.sh). Debian's postgresql-common would create and start a `main` cluster on
# port 5432 at install time; the createcluster.d drop-in written below, before the install,
# stops that (a drop-in, not createcluster.conf itself, which is the package's conffile), so no
# PostgreSQL server listens here beyond the tests' (unix sockets in temporary directories).
# tests/integration/console.sh: the clinician's console in headless Chromium via WebDriver.
browser_test_packages=(
  chromium chromium-driver python3-selenium
)

if [[ "${1:-}" == "--runtime" ]]; then
  packages=("${runtime_packages[@]}")
elif [[ "${1:-}" == "--build" ]]; then
  packages=("${build_packages[@]}")
else
  packages=("${build_packages[@]}" "${browser_test_packages[@]}")
fi

SUDO=""
if [[ $(id -u) -ne 0 ]]; then SUDO="sudo"; fi

missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [[ " ${missing[*]} " == *" postgresql-15 "* ]]; then
  $SUDO mkdir -p /etc/postgresql-common/createcluster.d
  echo "create_main_cluster = false" |
    $SUDO tee /etc/postgresql-common/createcluster.d/safetune-no-main.conf >/dev/null
fi
updated=0
if (( ${#missing[@]} == 0 )); then
  echo "install-deps: all ${#packages[@]} packages already installed"
else
  echo "install-deps: installing ${missing[*]}"
  $SUDO apt-get update -qq
  updated=1
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi

# promtool (tests/integration/ops.sh runs `promtool check metrics` on /metrics), from Debian 12's
# `prometheus` package, unpacked rather than installed: installing it would also start a
# Prometheus server (its init script) listening on every address. Only the promtool binary
# (static, no dependencies) goes to /usr/local/bin.
if [[ "${1:-}" != "--runtime" ]] && ! command -v promtool >/dev/null; then
  echo "install-deps: unpacking promtool from Debian's prometheus package"
  (( updated )) || $SUDO apt-get update -qq
  tmp="$(mktemp -d)"
  (cd "$tmp" && $SUDO apt-get download -qq prometheus)
  dpkg-deb --fsys-tarfile "$tmp"/prometheus_*.deb | tar -x -C "$tmp" ./usr/bin/promtool
  $SUDO install -m 0755 "$tmp/usr/bin/promtool" /usr/local/bin/promtool
  rm -rf "$tmp"
fi
