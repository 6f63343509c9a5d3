#!/usr/bin/env bash
# Operations: /healthz, /readyz (also 503 while another process holds the write lock),
# /metrics in the Prometheus text format, graceful shutdown on SIGTERM / SIGINT (an in-flight
# request is answered first), a bind failure, `safetune migrate` on a fresh database and its
# refusal of a database newer than the binary.
source "$(dirname "$0")/lib.sh" "$1"
command -v sqlite3 >/dev/null || { echo "sqlite3 (CLI) is required" >&2; exit 2; }

# --- migrate ----------------------------------------------------------------------------------
FRESH="$WORK/fresh.db"
"$SAFETUNE" migrate --db "$FRESH" >"$WORK/m1.out" 2>&1 || fail "migrate on a fresh db: $(cat "$WORK/m1.out")"
ok
grep -q 'applied' "$WORK/m1.out" || fail "migrate did not report what it applied: $(cat "$WORK/m1.out")"
ok
expect_eq "$(sqlite3 "$FRESH" 'PRAGMA user_version')" 1 "user_version after migrate"
tables="$(sqlite3 "$FRESH" "SELECT group_concat(name, ' ') FROM (SELECT name FROM sqlite_master WHERE type = 'table' ORDER BY name)")"
expect_eq "$tables" "audit_log observations principals sessions suggestions tokens" "tables after migrate"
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
start_server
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
grep -Eq '^safetune_open_sessions 1$' "$BODY" || fail "open sessions is not 1: $(grep open_sessions "$BODY")"
ok
# Every sample line is "name{labels} value" or "name value" with a numeric value.
sample='^[a-zA-Z_:][a-zA-Z0-9_:]*(\{([a-zA-Z_][a-zA-Z0-9_]*="[^"]*",?)*\})? ([-+0-9.eE]+|[+-]?Inf|NaN)$'
bad="$(grep -v '^#' "$BODY" | grep -Ev "$sample" || true)"
[[ -z "$bad" ]] || fail "malformed metric lines: $bad"
ok

# The audit log recorded who did what.
expect_eq "$(sqlite3 "$DB" "SELECT count(*) FROM audit_log WHERE action = 'session.create'")" 2 "audited creates"
expect_eq "$(sqlite3 "$DB" "SELECT count(*) FROM audit_log WHERE action = 'session.archive' AND resource = '$S'")" 1 "audited archive"

# --- /readyz is 503 while another process holds the write lock --------------------------------
mkfifo "$WORK/lock.fifo"
sqlite3 "$DB" <"$WORK/lock.fifo" >/dev/null 2>&1 &
lock_pid=$!
ALL_PIDS+=("$lock_pid")
exec 9>"$WORK/lock.fifo"
echo 'BEGIN IMMEDIATE; SELECT 1;' >&9
sleep 0.3
req GET /readyz
expect_status 503
expect_json '.error.code' '"unavailable"'
[[ -n "$(header Retry-After)" ]] || fail "503 without Retry-After"
ok
req GET /healthz
expect_status 200
echo 'ROLLBACK;' >&9
exec 9>&-
wait_exit "$lock_pid" 5
req GET /readyz
expect_status 200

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
# A valid body padded with 48 KiB of whitespace, uploaded at 16 KiB/s: about 3 s in flight.
SLOW="$WORK/slow.json"
{ printf '{"model_type":"admets","subject_id":"slow"'; head -c 49152 /dev/zero | tr '\0' ' '; printf '}'; } >"$SLOW"
curl -sS -o "$WORK/slow.body" -w '%{http_code}' --max-time 20 --limit-rate 16K \
  -H "Authorization: Bearer $TOKEN" -H 'Content-Type: application/json' --data-binary "@$SLOW" \
  "$BASE/v1/sessions" >"$WORK/slow.status" 2>"$WORK/slow.err" &
curl_pid=$!
# An idle keep-alive connection must not hold the shutdown up.
exec 8<>"/dev/tcp/127.0.0.1/$PORT"
sleep 1
kill -TERM "$SERVER_PID"
wait_exit "$SERVER_PID" 15
expect_eq "$EXIT_CODE" 0 "serve exit code after SIGTERM"
exec 8>&-
set +e
wait "$curl_pid"
set -e
expect_eq "$(cat "$WORK/slow.status")" 201 "the in-flight request's status"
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
