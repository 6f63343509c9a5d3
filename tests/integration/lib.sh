# Shared helpers for the integration tests: a real `safetune serve` on a free port with a
# temporary database, driven by curl and jq. Source it from a test script:
#
#   source "$(dirname "$0")/lib.sh" "$1"     # $1: the safetune binary
#   start_server                            # sets PORT, BASE, TOKEN, SERVER_PID
#   req POST /v1/sessions '{"model_type":"admets","subject_id":"r1"}'
#   expect_status 201; expect_json .subject_id '"r1"'
#   finish                                  # prints the number of checks, exits 0
#
# Every server started here is killed on exit (trap), every wait is bounded, and each script
# works in its own temporary directory, so scripts can run in parallel (ctest -j).

set -euo pipefail

SAFETUNE="${1:?usage: $0 PATH/TO/safetune}"
[[ -x "$SAFETUNE" ]] || { echo "not executable: $SAFETUNE" >&2; exit 2; }
SAFETUNE="$(cd "$(dirname "$SAFETUNE")" && pwd)/$(basename "$SAFETUNE")"
command -v curl >/dev/null || { echo "curl is required" >&2; exit 2; }
command -v jq >/dev/null || { echo "jq is required" >&2; exit 2; }

WORK="$(mktemp -d "${TMPDIR:-/tmp}/safetune-it.XXXXXX")"
DB="$WORK/test.db"
CHECKS=0
SERVER_PID=""
FIRST_TOKEN_FILE=""
SERVER_N=0
ALL_PIDS=()
STATUS=""
BODY="$WORK/body"
HEADERS="$WORK/headers"
AUTH_TOKEN=""   # the token req sends; "" sends no Authorization header
PG_DIR=""       # start_postgres: the test PostgreSQL's directory
PG_URL=""       # start_postgres: its URL (database "postgres")
_LIB_DIR="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"

_cleanup() {
  local rc=$?
  for pid in "${ALL_PIDS[@]:-}"; do
    if [[ -n "$pid" ]] && kill -9 "$pid" 2>/dev/null; then wait "$pid" 2>/dev/null || true; fi
  done
  # A sanitizer report (the `sanitize`/`asan`/`tsan` presets' builds) in any server's stderr fails
  # the test even when every check passed: the report may come from a thread the checks never saw.
  local f
  for f in "$WORK"/server*.err; do
    if [[ -f "$f" ]] && grep -qE 'ERROR: (Address|Leak)Sanitizer|runtime error:|WARNING: ThreadSanitizer' "$f"; then
      echo "FAIL: sanitizer report in $f:" >&2
      grep -m1 -A40 -E 'ERROR: (Address|Leak)Sanitizer|runtime error:|WARNING: ThreadSanitizer' "$f" >&2
      [[ $rc -eq 0 || $rc -eq 77 ]] && rc=1
    fi
  done
  if [[ $rc -ne 0 && $rc -ne 77 ]]; then  # 77 is skip: nothing went wrong
    echo "---- last response: HTTP $STATUS" >&2
    [[ -f "$HEADERS" ]] && tr -d '\r' <"$HEADERS" >&2 || true
    [[ -f "$BODY" ]] && head -c 2000 "$BODY" >&2 && echo >&2 || true
    for f in "$WORK"/server*.err; do
      [[ -f "$f" ]] || continue
      echo "---- $f (last 20 lines)" >&2
      tail -n 20 "$f" >&2
    done
  fi
  if [[ -n "$PG_DIR" ]]; then bash "$_LIB_DIR/../test_postgres.sh" stop "$PG_DIR" || true; fi
  rm -rf "$WORK"
  exit $rc
}
trap _cleanup EXIT
trap 'exit 130' INT TERM

fail() {
  echo "FAIL: $*" >&2
  exit 1
}

ok() {
  CHECKS=$((CHECKS + 1))
}

finish() {
  echo "ok: $CHECKS checks passed ($(basename "$0"))"
  exit 0
}

# start_postgres: a throwaway PostgreSQL server for this script (tests/test_postgres.sh: initdb
# in a temporary directory, an unprivileged owner, a unix socket only), stopped and removed on
# exit, and by its watchdog if this shell dies; sets PG_URL. Skips (77) where PostgreSQL is not
# installed or the safetune binary has no PostgreSQL backend.
start_postgres() {
  local rc=0
  PG_DIR="$(mktemp -d "${TMPDIR:-/tmp}/safetune-pg.XXXXXX")"
  PG_URL="$(bash "$_LIB_DIR/../test_postgres.sh" start "$PG_DIR" $$ 2>"$WORK/postgres.err")" || rc=$?
  if (( rc == 77 )); then
    PG_DIR=""
    # .ci/run sets SAFETUNE_REQUIRE_POSTGRES: there a missing PostgreSQL fails, never skips.
    [[ -z "${SAFETUNE_REQUIRE_POSTGRES:-}" ]] || fail "$(cat "$WORK/postgres.err")"
    skip "$(cat "$WORK/postgres.err")"
  fi
  (( rc == 0 )) || fail "the test PostgreSQL did not start: $(cat "$WORK/postgres.err")"
  if "$SAFETUNE" migrate --db "postgresql://safetune@/nonexistent?host=/nonexistent" 2>&1 |
    grep -q "not compiled into"; then
    [[ -z "${SAFETUNE_REQUIRE_POSTGRES:-}" ]] || fail "this safetune has no PostgreSQL backend"
    skip "this safetune has no PostgreSQL backend (libpq-dev was not found when it was built)"
  fi
}

# skip REASON: ends the script with 77, which ctest reports as skipped (SKIP_RETURN_CODE).
skip() {
  echo "SKIP: $* ($CHECKS checks passed before, $(basename "$0"))"
  exit 77
}

# shared_data_path REL: REL under the read-only shared data folder, found as the unit tests find
# it (tests/shared_data.h): $SAFETUNE_SHARED_DIR, else the configured default that ctest passes in
# SAFETUNE_SHARED_DIR_DEFAULT, else ../shared beside the checkout.
shared_data_path() {
  local dir="${SAFETUNE_SHARED_DIR:-${SAFETUNE_SHARED_DIR_DEFAULT:-}}"
  [[ -n "$dir" ]] || dir="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)/../shared"
  echo "$dir/$1"
}

# start_server [extra serve flags...]
# Starts `safetune serve` on 127.0.0.1:0 over $DB (override with DB=...), waits (<= 15 s) for its
# "listening" log line and sets PORT, BASE, SERVER_PID, SERVER_OUT, SERVER_ERR. When this start
# issued the first admin token, TOKEN is set (and made the default AUTH_TOKEN) and FIRST_TOKEN_FILE
# names the 0600 file it was written to (the path comes from the "first access token written" log
# line; with --print-first-token the token is read from stdout instead and FIRST_TOKEN_FILE is "").
start_server() {
  SERVER_N=$((SERVER_N + 1))
  SERVER_OUT="$WORK/server$SERVER_N.out"
  SERVER_ERR="$WORK/server$SERVER_N.err"
  "$SAFETUNE" serve --db "$DB" --listen 127.0.0.1:0 "$@" >"$SERVER_OUT" 2>"$SERVER_ERR" &
  SERVER_PID=$!
  ALL_PIDS+=("$SERVER_PID")
  local i
  PORT=""
  for ((i = 0; i < 300; i++)); do
    PORT="$(grep '"msg":"listening"' "$SERVER_ERR" 2>/dev/null | head -n 1 | jq -r '.port' 2>/dev/null || true)"
    [[ -n "$PORT" && "$PORT" != "null" ]] && break
    PORT=""
    if ! kill -0 "$SERVER_PID" 2>/dev/null; then
      cat "$SERVER_ERR" >&2
      fail "safetune serve exited before listening"
    fi
    sleep 0.05
  done
  [[ -n "$PORT" ]] || fail "safetune serve did not log 'listening' within 15 s"
  BASE="http://127.0.0.1:$PORT"
  local first=""
  FIRST_TOKEN_FILE="$(grep '"msg":"first access token written"' "$SERVER_ERR" | head -n 1 |
    jq -r '.path' 2>/dev/null || true)"
  if [[ -n "$FIRST_TOKEN_FILE" && "$FIRST_TOKEN_FILE" != null ]]; then
    first="$(head -n 1 "$FIRST_TOKEN_FILE")"
  else
    FIRST_TOKEN_FILE=""
    first="$(grep '^st_' "$SERVER_OUT" | head -n 1 || true)"
  fi
  if [[ -n "$first" ]]; then
    TOKEN="$first"
    AUTH_TOKEN="$TOKEN"
  fi
}

# wait_exit PID SECONDS: waits for PID to exit; sets EXIT_CODE. Fails when it does not exit.
wait_exit() {
  local pid=$1 limit=$2 i
  for ((i = 0; i < limit * 20; i++)); do
    if ! kill -0 "$pid" 2>/dev/null; then
      set +e
      wait "$pid"
      EXIT_CODE=$?
      set -e
      return 0
    fi
    sleep 0.05
  done
  fail "process $pid did not exit within $limit s"
}

# stop_server: SIGTERM and wait (<= 15 s) for a graceful exit; sets EXIT_CODE.
stop_server() {
  kill -TERM "$SERVER_PID"
  wait_exit "$SERVER_PID" 15
}

# kill_server: SIGKILL (no cleanup at all), as a power cut would.
kill_server() {
  kill -9 "$SERVER_PID" 2>/dev/null || true
  set +e
  wait "$SERVER_PID" 2>/dev/null
  set -e
}

# req METHOD PATH [BODY] [extra curl args...]
# Sends a request to $BASE with $AUTH_TOKEN (if any) and, when BODY is not empty, Content-Type:
# application/json. Sets STATUS; the body is in $BODY and the headers in $HEADERS.
req() {
  local method=$1 path=$2 data=${3:-}
  shift $(($# < 3 ? $# : 3))
  local args=(-sS -o "$BODY" -D "$HEADERS" -w '%{http_code}' -X "$method" --max-time 20)
  [[ -n "$AUTH_TOKEN" ]] && args+=(-H "Authorization: Bearer $AUTH_TOKEN")
  if [[ -n "$data" ]]; then
    args+=(-H 'Content-Type: application/json' --data-binary "$data")
  fi
  STATUS="$(curl "${args[@]}" "$@" "$BASE$path")" || fail "curl $method $path failed"
}

# expect_status CODE: the last response's status.
expect_status() {
  [[ "$STATUS" == "$1" ]] || fail "expected HTTP $1, got $STATUS: $(head -c 500 "$BODY")"
  ok
}

# jbody FILTER: jq over the last response body (raw output).
jbody() {
  jq -r "$1" "$BODY"
}

# expect_json FILTER EXPECTED: jq's FILTER of the last body equals the JSON value EXPECTED, as JSON
# values (so 4.0 and 4 are the same number). One jq process per check: on a shared, loaded
# machine every exec counts.
expect_json() {
  if ! jq -e --argjson want "$2" "($1) == \$want" "$BODY" >/dev/null 2>&1; then
    fail "$1: expected $2, got $(jq -c "$1" "$BODY" 2>&1 | head -c 500)"
  fi
  ok
}

# expect_error STATUS CODE [FIELD]: an error response of the documented shape, with the
# X-Request-Id header repeated in the body. CODE may be an alternation
# ("invalid_argument|unknown_field") where the spec leaves the code open.
expect_error() {
  expect_status "$1"
  local code field mtype rid
  IFS=$'\t' read -r code field mtype rid < <(jq -r \
    '[.error.code, (.error.field // "<none>"), (.error.message | type), (.error.request_id // "<none>")] | @tsv' \
    "$BODY" 2>/dev/null) || fail "error body is not of the documented shape: $(head -c 300 "$BODY")"
  [[ "$code" =~ ^($2)$ ]] || fail "error code: expected $2, got $code: $(head -c 300 "$BODY")"
  ok
  if [[ $# -ge 3 ]]; then
    [[ "$field" == "$3" ]] || fail "error field: expected $3, got $field: $(head -c 300 "$BODY")"
    ok
  fi
  [[ "$mtype" == string ]] || fail "error message is not a string: $(head -c 300 "$BODY")"
  ok
  get_header X-Request-Id
  [[ -n "$HV" ]] || fail "no X-Request-Id header on an error response"
  [[ "$rid" == "$HV" ]] || fail "error.request_id '$rid' differs from X-Request-Id '$HV'"
  ok
}

# get_header NAME: sets HV to the value of a header of the last response (case-insensitive), or
# empty (bash builtins only).
get_header() {
  local want="${1,,}" name value line
  HV=""
  while IFS= read -r line; do
    line="${line%$'\r'}"
    [[ "$line" == *:* ]] || continue
    name="${line%%:*}"
    value="${line#*:}"
    value="${value# }"
    if [[ "${name,,}" == "$want" ]]; then HV="$value"; return 0; fi
  done <"$HEADERS"
}

# header NAME: prints the header's value (for $(...) use).
header() {
  get_header "$1"
  printf '%s\n' "$HV"
}

expect_header() {
  get_header "$1"
  [[ "$HV" == "$2" ]] || fail "header $1: expected '$2', got '$HV'"
  ok
}

# expect_allow "GET, POST": the Allow header names exactly these methods (in any order).
expect_allow() {
  get_header Allow
  local got want
  IFS=', ' read -r -a got <<<"$HV"
  IFS=', ' read -r -a want <<<"$1"
  got="$(printf '%s\n' "${got[@]}" | sort | tr '\n' ' ')"
  want="$(printf '%s\n' "${want[@]}" | sort | tr '\n' ' ')"
  [[ "$got" == "$want" ]] || fail "Allow: expected '$1', got '$HV'"
  ok
}

# expect_eq GOT EXPECTED WHAT
expect_eq() {
  [[ "$1" == "$2" ]] || fail "$3: expected '$2', got '$1'"
  ok
}

# check_awk EXPR MESSAGE: fails unless the awk expression is true.
check_awk() {
  awk "BEGIN { exit !($1) }" || fail "$2"
  ok
}

# sigmoid_rat_ds AMPLITUDE NOISE_SEED D0 D_INF A_THR W NOISE_SD: a simulated rat's DS reading,
# d0 - (d0 - d_inf) * sigmoid((a - a_thr) / w) + N(0, noise_sd^2) (Box-Muller from awk's seeded
# rand), clipped to [-1, 1], printed with 6 decimals.
sigmoid_rat_ds() {
  awk -v a="$1" -v s="$2" -v d0="$3" -v dinf="$4" -v thr="$5" -v w="$6" -v sd="$7" 'BEGIN {
    srand(s); u1 = rand(); u2 = rand(); if (u1 < 1e-12) u1 = 1e-12
    n = sqrt(-2 * log(u1)) * cos(6.283185307179586 * u2)
    v = d0 - (d0 - dinf) / (1 + exp(-(a - thr) / w)) + sd * n
    if (v > 1) v = 1; if (v < -1) v = -1
    printf "%.6f", v
  }'
}

# log_has PATTERN [FILE]: the server's stderr log contains a line matching PATTERN (grep -E).
log_has() {
  grep -Eq "$1" "${2:-$SERVER_ERR}" || fail "no log line matching '$1' in ${2:-$SERVER_ERR}"
  ok
}

# create_session SUBJECT [EXTRA JSON MEMBERS]: POST a minimal ADMETS session; echoes its id.
# observation_body I: the body of observation number I in OBS_BODY (deterministic, so a re-send
# is identical; no subshell: this machine's CPU is shared, and forks make a shell script slow).
observation_body() {
  local i=$1
  printf -v OBS_BODY '{"setting":{"amplitude":%d.%02d},"outcome":{"ds":0.%03d},"status":"completed"}' \
    $((i % 4)) $((i % 100)) $((i % 1000))
}

# observation_client ACKS BASE SESSION KEY_PREFIX FIRST LAST: posts observations FIRST..LAST
# of SESSION to BASE one after another, each with Idempotency-Key KEY_PREFIX-I; logs "I status id"
# per request to ACKS (status 000 when no answer arrived). Stops at the first failure (a crash
# test's kill). Run it in the background, one per client.
observation_client() {
  local acks=$1 base=$2 session=$3 prefix=$4 first=$5 last=$6 i code id line
  local out="${acks%/*}/resp.${acks##*/}"  # not acks.*: the callers cat that glob
  for ((i = first; i <= last; i++)); do
    observation_body "$i"
    code="$(curl -s -o "$out" -w '%{http_code}' --max-time 10 -X POST \
      -H "Authorization: Bearer $TOKEN" -H 'Content-Type: application/json' \
      -H "Idempotency-Key: $prefix-$i" --data-binary "$OBS_BODY" \
      "$base/v1/sessions/$session/observations" 2>/dev/null)" || code="000"
    id="-"
    if [[ "$code" == 2* ]]; then
      line="$(<"$out")"
      [[ "$line" =~ \"id\":\"(obs_[0-9a-f]+)\" ]] && id="${BASH_REMATCH[1]}"
    fi
    echo "$i $code $id" >>"$acks"
    [[ "$code" == 2* ]] || break
  done
}

create_session() {
  local extra=${2:-}
  req POST /v1/sessions "{\"model_type\":\"admets\",\"subject_id\":\"$1\"${extra:+,$extra}}"
  [[ "$STATUS" == 201 ]] || fail "create_session $1: HTTP $STATUS $(head -c 300 "$BODY")"
  local line=""
  IFS= read -r line <"$BODY" || true
  [[ "$line" =~ \"id\":\"(ses_[0-9a-f]+)\" ]] || fail "create_session $1: no id in $line"
  echo "${BASH_REMATCH[1]}"
}
