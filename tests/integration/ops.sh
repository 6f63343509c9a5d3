#!/usr/bin/env bash
# Operations: /healthz, /readyz (also 503 while another process holds the write lock, answered
# at once on the network thread while the worker pool is full),
# /metrics in the Prometheus text format (and as promtool checks it), graceful shutdown on SIGTERM / SIGINT (an in-flight
# request is answered first), a bind failure, `safetune migrate` on a fresh database and its
# refusal of a database newer than the binary.
source "$(dirname "$0")/lib.sh" "$1"
command -v sqlite3 >/dev/null || { echo "sqlite3 (CLI) is required" >&2; exit 2; }
command -v promtool >/dev/null || { echo "promtool is required (docker/install-deps.sh)" >&2; exit 2; }

# --- migrate ----------------------------------------------------------------------------------
FRESH="$WORK/fresh.db"
"$SAFETUNE" migrate --db "$FRESH" >"$WORK/m1.out" 2>&1 || fail "migrate on a fresh db: $(cat "$WORK/m1.out")"
ok
grep -q 'applied' "$WORK/m1.out" || fail "migrate did not report what it applied: $(cat "$WORK/m1.out")"
ok
NEWEST="$(find "$(dirname "$0")/../../migrations/sqlite" -name '[0-9][0-9][0-9][0-9]_*.sql' | wc -l)"
expect_eq "$(sqlite3 "$FRESH" 'PRAGMA user_version')" "$NEWEST" "user_version after migrate (one per migration)"
tables="$(sqlite3 "$FRESH" "SELECT group_concat(name, ' ') FROM (SELECT name FROM sqlite_master WHERE type = 'table' ORDER BY name)")"
expect_eq "$tables" "audit_log health_probe observations principals sessions suggestions tokens" "tables after migrate"
"$SAFETUNE" migrate --db "$FRESH" >"$WORK/m2.out" 2>&1 || fail "second migrate: $(cat "$WORK/m2.out")"
ok
grep -q 'up_to_date' "$WORK/m2.out" || fail "second migrate is not up_to_date: $(cat "$WORK/m2.out")"
ok

NEWER="$WORK/newer.db"
sqlite3 "$NEWER" 'PRAGMA user_version = 999'
set +e
"$SAFETUNE" migrate --db "$NEWER" >"$WORK/m3.out" 2>&1
rc=$?
set -e
[[ $rc -ne 0 ]] || fail "migrate accepted a database with user_version 999"
ok
grep -q 'newer' "$WORK/m3.out" || fail "migrate's refusal does not say the database is newer: $(cat "$WORK/m3.out")"
ok
expect_eq "$(sqlite3 "$NEWER" 'PRAGMA user_version')" 999 "user_version left alone"
expect_eq "$(sqlite3 "$NEWER" "SELECT count(*) FROM sqlite_master")" 0 "nothing created in the newer db"
set +e
"$SAFETUNE" serve --db "$NEWER" --listen 127.0.0.1:0 >"$WORK/s3.out" 2>"$WORK/s3.err" &
pid=$!
set -e
ALL_PIDS+=("$pid")
wait_exit "$pid" 10
[[ $EXIT_CODE -ne 0 ]] || fail "serve accepted a database with user_version 999"
ok
grep -q 'newer' "$WORK/s3.err" || fail "serve's refusal does not say the database is newer: $(cat "$WORK/s3.err")"
ok

# --- a server on the migrated database --------------------------------------------------------
DB="$FRESH"
# One worker and a queue of one, so that a request stuck on the database fills the pool.
start_server --workers 1 --queue-limit 1
expect_eq "$(sqlite3 "$DB" 'PRAGMA journal_mode')" wal "journal mode"

req GET /healthz
expect_status 200
expect_json . '{"status":"ok"}'
req GET /readyz
expect_status 200
expect_json . '{"status":"ready"}'

S="$(create_session rat-1)"
create_session rat-2 >/dev/null
req POST "/v1/sessions/$S/archive"
expect_status 200
req GET /v1/sessions/ses_000000000000000000000000
expect_status 404

req GET /metrics
expect_status 200
[[ "$(header Content-Type)" == text/plain* ]] || fail "metrics Content-Type is '$(header Content-Type)'"
ok
grep -q '^# TYPE safetune_http_requests_total counter$' "$BODY" || fail "no counter TYPE line"
ok
grep -Eq '^safetune_http_requests_total\{method="GET",route="/healthz",status="200"\} 1$' "$BODY" ||
  fail "healthz not counted: $(grep requests_total "$BODY")"
ok
grep -Eq '^safetune_http_requests_total\{method="POST",route="/v1/sessions",status="201"\} 2$' "$BODY" ||
  fail "session creates not counted"
ok
grep -Eq '^safetune_http_requests_total\{method="GET",route="/v1/sessions/\{id\}",status="404"\} 1$' "$BODY" ||
  fail "404 on a session not counted by route pattern"
ok
grep -q '^# TYPE safetune_http_request_duration_seconds histogram$' "$BODY" || fail "no histogram"
ok
grep -Eq '^safetune_http_request_duration_seconds_bucket\{method="POST",route="/v1/sessions",le="\+Inf"\} 2$' "$BODY" ||
  fail "no +Inf bucket for session creates"
ok
grep -Eq '^safetune_http_request_duration_seconds_count\{method="POST",route="/v1/sessions"\} 2$' "$BODY" ||
  fail "no histogram count"
ok
grep -q '^# TYPE safetune_open_sessions gauge$' "$BODY" || fail "no open sessions gauge"
ok
# The gauges come from the storage probe (about once a second), not from the scrape: wait for
# the first probe after the archive (bounded generously: a loaded disk makes probes slow).
for ((i = 0; i < 300; i++)); do
  grep -Eq '^safetune_open_sessions 1$' "$BODY" && break
  sleep 0.1
  req GET /metrics
done
grep -Eq '^safetune_open_sessions 1$' "$BODY" || fail "open sessions is not 1: $(grep open_sessions "$BODY")"
ok
# Every sample line is "name{labels} value" or "name value" with a numeric value.
sample='^[a-zA-Z_:][a-zA-Z0-9_:]*(\{([a-zA-Z_][a-zA-Z0-9_]*="[^"]*",?)*\})? ([-+0-9.eE]+|[+-]?Inf|NaN)$'
bad="$(grep -v '^#' "$BODY" | grep -Ev "$sample" || true)"
[[ -z "$bad" ]] || fail "malformed metric lines: $bad"
ok
# Prometheus's own checker: every metric has HELP and TYPE, names and values are well formed.
promtool check metrics <"$BODY" >"$WORK/promtool.out" 2>&1 ||
  fail "promtool check metrics: $(cat "$WORK/promtool.out")"
ok

# The audit log recorded who did what.
expect_eq "$(sqlite3 "$DB" "SELECT count(*) FROM audit_log WHERE action = 'session.create'")" 2 "audited creates"
expect_eq "$(sqlite3 "$DB" "SELECT count(*) FROM audit_log WHERE action = 'session.archive' AND resource = '$S'")" 1 "audited archive"

# --- another process holds the write lock: a write waits on the only worker and fills the pool;
# /readyz, answered on the network thread from the storage probe, turns 503 within seconds.
# Every step waits for an event, never for a lucky interleaving:
#  1. the sqlite3 CLI takes the lock and says so. Its BEGIN IMMEDIATE may meet the server's own
#     short writes (the probe commits once a second, the access recorder in batches), so it has
#     a busy timeout, and -bail ends it on any error instead of carrying on without the lock;
#  2. one write is sent, with nothing else in flight, so it is the request the only worker runs
#     (no GET can race it for the worker and have it refused);
#  3. /readyz (no worker) reports the probe's finding that the server's own writers hold the
#     write lock: the write is on the worker, inside its 5 s busy timeout;
#  4. only then a worker route is asked for, and the full pool must answer 503 at once. -------
mkfifo "$WORK/lock.fifo" "$WORK/lock.out"
sqlite3 -bail -cmd '.timeout 30000' "$DB" <"$WORK/lock.fifo" >"$WORK/lock.out" 2>"$WORK/lock.err" &
lock_pid=$!
ALL_PIDS+=("$lock_pid")
exec 9>"$WORK/lock.fifo" 10<"$WORK/lock.out"
echo "BEGIN IMMEDIATE; SELECT 'locked';" >&9
IFS= read -r -t 60 line <&10 || true
[[ "$line" == locked ]] || fail "the sqlite3 CLI did not take the write lock: $(cat "$WORK/lock.err")"
ok
# A write waits for the lock (busy timeout, 5 s) on the only worker...
curl -sS -o "$WORK/write.body" -w '%{http_code}' --max-time 20 -H "Authorization: Bearer $TOKEN" \
  -H 'Content-Type: application/json' -d '{"model_type":"admets","subject_id":"locked"}' \
  "$BASE/v1/sessions" >"$WORK/write.status" &
write_pid=$!
# ...which the probe sees within about two of its cycles (1 s apart, 1 s wait for the mutex).
writers='the server.s writers held the write lock'
for ((i = 0; i < 300; i++)); do
  req GET /readyz
  [[ "$STATUS" == 503 ]] && grep -q "$writers" "$BODY" && break
  kill -0 "$write_pid" 2>/dev/null || fail "the write ended before the probe saw it wait: HTTP $(cat "$WORK/write.status")"
  sleep 0.1
done
grep -q "$writers" "$BODY" || fail "the probe never saw the write wait for the lock: $(cat "$BODY")"
ok
expect_error 503 unavailable
[[ -n "$(header Retry-After)" ]] || fail "/readyz 503 without Retry-After"
ok
# ...so a worker route is refused with 503 + Retry-After (the pool of one is full)...
req GET /v1/model-types
expect_error 503 unavailable
[[ -n "$(header Retry-After)" ]] || fail "pool-full 503 without Retry-After"
ok
# ...while /healthz, /readyz and /metrics, on the network thread, still answer.
req GET /healthz
expect_status 200
req GET /metrics
expect_status 200
grep -Eq '^safetune_ready 0$' "$BODY" || fail "safetune_ready is not 0 while locked"
ok
set +e
wait "$write_pid"
set -e
expect_eq "$(cat "$WORK/write.status")" 503 "a write that waited out the busy timeout"
expect_eq "$(jq -r .error.code "$WORK/write.body")" unavailable "the waited-out write's error code"
echo 'ROLLBACK;' >&9
exec 9>&- 10<&-
wait_exit "$lock_pid" 5
# The next probe that can write makes the server ready again (a cycle is about a second).
for ((i = 0; i < 300; i++)); do
  req GET /readyz
  [[ "$STATUS" == 200 ]] && break
  sleep 0.1
done
expect_status 200
req GET /metrics
grep -Eq '^safetune_http_rejected_total\{reason="pool_full"\} 1$' "$BODY" || fail "pool_full not counted once"
ok

# --- bind failure -----------------------------------------------------------------------------
set +e
"$SAFETUNE" serve --db "$WORK/other.db" --listen "127.0.0.1:$PORT" >"$WORK/b.out" 2>"$WORK/b.err" &
pid=$!
set -e
ALL_PIDS+=("$pid")
wait_exit "$pid" 10
[[ $EXIT_CODE -ne 0 ]] || fail "a second server on port $PORT exited 0"
ok
grep -q "cannot listen on 127.0.0.1:$PORT" "$WORK/b.err" || fail "bind failure message: $(cat "$WORK/b.err")"
ok
grep -qi "in use" "$WORK/b.err" || fail "bind failure does not say the address is in use: $(cat "$WORK/b.err")"
ok
req GET /healthz
expect_status 200

# --- graceful shutdown: an in-flight request is answered, then exit 0 --------------------------
# The request is driven by hand over /dev/tcp: headers with Expect: 100-continue, then SIGTERM once
# the server has answered "100 Continue" (so it has parsed the headers: the request is in
# flight), then the body. The server must wait for it, answer it, and only then exit.
SLOW_BODY='{"model_type":"admets","subject_id":"slow"}'
exec 7<>"/dev/tcp/127.0.0.1/$PORT"
printf 'POST /v1/sessions HTTP/1.1\r\nHost: 127.0.0.1\r\nAuthorization: Bearer %s\r\nContent-Type: application/json\r\nContent-Length: %d\r\nExpect: 100-continue\r\n\r\n' \
  "$TOKEN" "${#SLOW_BODY}" >&7
IFS= read -r -t 10 line <&7 || fail "no interim response to Expect: 100-continue"
[[ "$line" == "HTTP/1.1 100 Continue"* ]] || fail "expected 100 Continue, got '$line'"
ok
IFS= read -r -t 10 line <&7   # the blank line ending the interim response
# An idle keep-alive connection must not hold the shutdown up.
exec 8<>"/dev/tcp/127.0.0.1/$PORT"
kill -TERM "$SERVER_PID"
sleep 0.5
kill -0 "$SERVER_PID" 2>/dev/null || fail "the server exited with a request in flight"
ok
printf '%s' "$SLOW_BODY" >&7
IFS= read -r -t 10 line <&7 || fail "no response to the in-flight request"
[[ "$line" == "HTTP/1.1 201 Created"* ]] || fail "in-flight request: expected 201, got '$line'"
ok
: >"$WORK/slow.body"
while IFS= read -r -t 10 line <&7; do
  line="${line%$'\r'}"
  [[ -z "$line" ]] && break
  [[ "${line,,}" == connection:* ]] && expect_eq "${line,,}" "connection: close" "Connection header while stopping"
done
IFS= read -r -t 10 line <&7 || true
printf '%s' "$line" >"$WORK/slow.body"
wait_exit "$SERVER_PID" 15
expect_eq "$EXIT_CODE" 0 "serve exit code after SIGTERM"
exec 7>&- 8>&-
log_has '"msg":"signal received".*SIGTERM'
log_has '"msg":"stopped cleanly"'
SLOW_ID="$(jq -r .id "$WORK/slow.body")"
expect_eq "$(sqlite3 "$DB" "SELECT subject_id FROM sessions WHERE id = '$SLOW_ID'")" slow "in-flight session stored"
expect_eq "$(sqlite3 "$DB" 'PRAGMA integrity_check')" ok "integrity after shutdown"
# A clean close checkpoints the WAL.
[[ ! -s "$DB-wal" ]] || fail "WAL not checkpointed at shutdown ($(stat -c %s "$DB-wal") bytes)"
ok

# SIGINT is graceful too, and the data is there after the restart.
start_server --quiet
req GET "/v1/sessions/$SLOW_ID"
expect_status 200
kill -INT "$SERVER_PID"
wait_exit "$SERVER_PID" 15
expect_eq "$EXIT_CODE" 0 "serve exit code after SIGINT"
log_has '"msg":"stopped cleanly"'

# --- CLI basics ---------------------------------------------------------------------------------
"$SAFETUNE" --version | grep -Eq '^safetune [0-9]+\.[0-9]+\.[0-9]+' || fail "--version"
ok
"$SAFETUNE" --help | grep -q 'serve' || fail "--help does not list serve"
ok
set +e
"$SAFETUNE" serve --listen nonsense >/dev/null 2>&1
rc=$?
"$SAFETUNE" serve --bogus-flag >/dev/null 2>&1
rc2=$?
set -e
[[ $rc -ne 0 && $rc2 -ne 0 ]] || fail "bad serve flags were accepted ($rc, $rc2)"
ok

finish
