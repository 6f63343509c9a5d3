#!/usr/bin/env bash
# Load benchmark of the HTTP service with wrk (not a test; never run by ctest).
#
#   tests/bench/server/load.sh build/release/safetune            # 20 s per scenario
#   DURATION=5s CONNECTIONS=8 tests/bench/server/load.sh ./safetune
#
# Starts `safetune serve --quiet` (no access log) on 127.0.0.1:0 over a fresh temporary database
# (its token made beforehand with `safetune token create`), creates one ADMETS session, then runs wrk on
#   1. GET  /v1/sessions/{id}
#   2. POST /v1/sessions/{id}/observations, each with a fresh Idempotency-Key (a durable
#      transaction per request: WAL, synchronous=FULL, BEGIN IMMEDIATE)
#   3. POST /v1/sessions/{id}/observations without Idempotency-Key
#   4. as 2, while two more wrk processes flood GET /readyz and GET /metrics
# and writes req/s, p50 and p99 as a markdown table to docs/performance/server_load.md (OUT=...), with
# the machine and the commands. Environment knobs: DURATION (20s), CONNECTIONS (16),
# WRK_THREADS (1; wrk shares the 2 cores with the server), SERVER_FLAGS (extra serve flags),
# OUT (the markdown file), DB (default a fresh SQLite file; a postgresql:// URL of an empty
# database benchmarks the PostgreSQL backend, e.g. one started by tests/test_postgres.sh with
# SAFETUNE_PG_SERVER_OPTS="-c fsync=on -c full_page_writes=on" for durable figures).
set -euo pipefail

SAFETUNE="${1:?usage: $0 PATH/TO/safetune}"
HERE="$(cd "$(dirname "$0")" && pwd)"
ROOT="$(cd "$HERE/../../.." && pwd)"
DURATION="${DURATION:-20s}"
CONNECTIONS="${CONNECTIONS:-16}"
WRK_THREADS="${WRK_THREADS:-1}"
SERVER_FLAGS="${SERVER_FLAGS:-}"
OUT="${OUT:-$ROOT/docs/performance/server_load.md}"
for tool in wrk curl jq; do
  command -v "$tool" >/dev/null || { echo "$tool is required (docker/install-deps.sh)" >&2; exit 2; }
done

WORK="$(mktemp -d "${TMPDIR:-/tmp}/safetune-bench.XXXXXX")"
SERVER_PID=""
cleanup() {
  if [[ -n "$SERVER_PID" ]] && kill "$SERVER_PID" 2>/dev/null; then wait "$SERVER_PID" 2>/dev/null || true; fi
  rm -rf "$WORK"
}
trap cleanup EXIT

DB="${DB:-$WORK/bench.db}"
"$SAFETUNE" migrate --db "$DB" >/dev/null
export SAFETUNE_TOKEN="$("$SAFETUNE" token create --db "$DB" --name bench | grep '^st_' | head -n 1)"
[[ "$SAFETUNE_TOKEN" == st_* ]] || { echo "could not create a token" >&2; exit 1; }
# --rate-limit 0: the benchmark measures the server's capacity from one principal, far above the
# default per-principal rate (200/s); SERVER_FLAGS may set another.
# shellcheck disable=SC2086
"$SAFETUNE" serve --db "$DB" --listen 127.0.0.1:0 --quiet --rate-limit 0 $SERVER_FLAGS \
  >"$WORK/server.out" 2>"$WORK/server.err" &
SERVER_PID=$!
PORT=""
for ((i = 0; i < 200; i++)); do
  PORT="$(grep '"msg":"listening"' "$WORK/server.err" 2>/dev/null | head -n 1 | jq -r .port 2>/dev/null || true)"
  [[ -n "$PORT" && "$PORT" != null ]] && break
  kill -0 "$SERVER_PID" 2>/dev/null || { cat "$WORK/server.err" >&2; exit 1; }
  sleep 0.05
done
[[ -n "$PORT" && "$PORT" != null ]] || { echo "server did not start" >&2; exit 1; }
SERVER_CONFIG="$(grep '"msg":"listening"' "$WORK/server.err" | head -n 1 | jq -c '{io_threads, workers}')"
BASE="http://127.0.0.1:$PORT"
LOAD_BEFORE="$(cut -d" " -f1-3 /proc/loadavg)"
SESSION="$(curl -sS -H "Authorization: Bearer $SAFETUNE_TOKEN" -H 'Content-Type: application/json' \
  -d '{"model_type":"admets","subject_id":"bench-rat","seed":1}' "$BASE/v1/sessions" | jq -r .id)"
[[ "$SESSION" == ses_* ]] || { echo "could not create a session" >&2; exit 1; }

# to_ms "1.23ms" -> 1.23
to_ms() {
  awk -v v="$1" 'BEGIN {
    if (v ~ /us$/) { sub(/us$/, "", v); printf "%.2f", v / 1000 }
    else if (v ~ /ms$/) { sub(/ms$/, "", v); printf "%.2f", v }
    else if (v ~ /s$/) { sub(/s$/, "", v); printf "%.2f", v * 1000 }
    else printf "?"
  }'
}

ROWS=()
COMMANDS=()
# run NAME LUA PATH [ENV=VALUE...]
run() {
  local name=$1 lua=$2 path=$3
  shift 3
  local cmd=(wrk -t"$WRK_THREADS" -c"$CONNECTIONS" -d"$DURATION" --latency -s "$HERE/$lua" "$BASE$path")
  echo "== $name: ${*:+$* }${cmd[*]}" >&2
  env "$@" "${cmd[@]}" >"$WORK/wrk.txt"
  cat "$WORK/wrk.txt" >&2
  local rps p50 p99 non2xx errors requests
  rps="$(awk '/^Requests\/sec:/ {printf "%.0f", $2}' "$WORK/wrk.txt")"
  p50="$(to_ms "$(awk '$1 == "50%" {print $2}' "$WORK/wrk.txt")")"
  p99="$(to_ms "$(awk '$1 == "99%" {print $2}' "$WORK/wrk.txt")")"
  requests="$(awk '/requests in/ {print $1}' "$WORK/wrk.txt")"
  non2xx="$(awk -F': *' '/Non-2xx or 3xx responses/ {print $2}' "$WORK/wrk.txt")"
  errors="$(awk '/Socket errors/ {sub(/^ *Socket errors: */, ""); print}' "$WORK/wrk.txt")"
  ROWS+=("| $name | $rps | $p50 | $p99 | $requests | ${non2xx:-0} | ${errors:-none} |")
  COMMANDS+=("${*:+$* }${cmd[*]/#$HERE\//tests/bench/server/}")
}

run "GET /v1/sessions/{id}" get_session.lua "/v1/sessions/$SESSION"
run "POST observation (Idempotency-Key)" post_observation.lua "/v1/sessions/$SESSION/observations" SAFETUNE_IDEMPOTENCY=1
run "POST observation (no key)" post_observation.lua "/v1/sessions/$SESSION/observations" SAFETUNE_IDEMPOTENCY=0
# Issue 14: clinical writes while the unauthenticated operations routes are flooded (8 + 8 more
# connections on /readyz and /metrics for the whole scenario).
wrk -t1 -c8 -d"$DURATION" "$BASE/readyz" >"$WORK/flood_readyz.txt" 2>&1 &
FLOOD1=$!
wrk -t1 -c8 -d"$DURATION" "$BASE/metrics" >"$WORK/flood_metrics.txt" 2>&1 &
FLOOD2=$!
run "POST observation (Idempotency-Key), /readyz + /metrics flooded" post_observation.lua "/v1/sessions/$SESSION/observations" SAFETUNE_IDEMPOTENCY=1
wait "$FLOOD1" "$FLOOD2" || true
FLOOD_RPS="$(awk '/^Requests\/sec:/ {printf "%.0f", $2}' "$WORK/flood_readyz.txt") /readyz/s and $(awk '/^Requests\/sec:/ {printf "%.0f", $2}' "$WORK/flood_metrics.txt") /metrics/s"
STORED="$(curl -sS -H "Authorization: Bearer $SAFETUNE_TOKEN" "$BASE/v1/sessions/$SESSION" | jq -r .observation_count)"

# Durability sanity: every acknowledged POST is stored (wrk's count omits requests cut off at the end).
kill -TERM "$SERVER_PID"
wait "$SERVER_PID" || true
SERVER_PID=""

CPU="$(lscpu | awk -F': *' '/^Model name/ {print $2; exit}')"
{
  echo "# Server load benchmark (wrk)"
  echo
  echo "Measured by \`tests/bench/server/load.sh\` on $(date -u +%Y-%m-%d) (UTC)."
  echo
  echo "- Machine: $(nproc) vCPU ($CPU), $(awk '/MemTotal/ {printf "%.0f GiB", $2 / 1048576}' /proc/meminfo) RAM, Debian $(cat /etc/debian_version), $(g++ --version | head -n 1), Release build."
  echo "- Server: \`safetune serve --quiet --rate-limit 0${SERVER_FLAGS:+ $SERVER_FLAGS}\` $SERVER_CONFIG, SQLite WAL with synchronous=FULL, on the same 2 vCPUs as wrk."
  echo "- Load average before the run: $LOAD_BEFORE (other work on the machine skews the numbers)."
  echo "- Load: wrk $WRK_THREADS thread(s), $CONNECTIONS keep-alive connections, $DURATION per scenario, one session."
  echo "- Targets (issue 2): >= 3000 GET/s, >= 500 observation POSTs/s, p99 < 20 ms."
  echo
  echo "| scenario | req/s | p50 (ms) | p99 (ms) | requests | non-2xx | socket errors |"
  echo "| --- | ---: | ---: | ---: | ---: | ---: | --- |"
  printf '%s\n' "${ROWS[@]}"
  echo
  echo "The flooded scenario ran two more wrk processes (8 connections each) on /readyz and /metrics: $FLOOD_RPS."
  echo
  echo "Observations stored after the POST runs: $STORED (each one acknowledged = one committed, fsynced transaction)."
  echo
  echo "Commands (\$SAFETUNE_TOKEN and the port come from the server started by the script):"
  echo
  echo '```'
  echo "tests/bench/server/load.sh $SAFETUNE   # DURATION=$DURATION CONNECTIONS=$CONNECTIONS WRK_THREADS=$WRK_THREADS"
  printf '%s\n' "${COMMANDS[@]}"
  echo '```'
} >"$OUT.tmp"
mv "$OUT.tmp" "$OUT"
echo "wrote $OUT" >&2
