#!/usr/bin/env bash
# Connection caps (issue 14: with nofile = 1024, 1,100 idle sockets from one client stopped
# everybody). Here the same at a smaller scale: the server runs with an open-file limit of 128,
# and idle sockets from 127.0.0.1 (the whole 127.0.0.0/8 is loopback on Linux) must neither lock
# out a client from 127.0.0.2 (--max-connections-per-client) nor stop the server for good
# (--max-connections). Sockets over a cap are closed at once, and the log stays short.
source "$(dirname "$0")/lib.sh" "$1"

REAL_SAFETUNE="$SAFETUNE"
SAFETUNE="$WORK/safetune-nofile-128"
printf '#!/usr/bin/env bash\nulimit -n 128\nexec "%s" "$@"\n' "$REAL_SAFETUNE" >"$SAFETUNE"
chmod +x "$SAFETUNE"

IDLE_FDS=()
# open_idle N: N connections from 127.0.0.1 that send nothing (their descriptors in IDLE_FDS).
open_idle() {
  local i fd
  for ((i = 0; i < $1; i++)); do
    exec {fd}<>"/dev/tcp/127.0.0.1/$PORT" || fail "connect #$i failed"
    IDLE_FDS+=("$fd")
  done
}
close_idle() {
  local fd
  for fd in "${IDLE_FDS[@]}"; do exec {fd}>&-; done
  IDLE_FDS=()
}
# count_idle_open: how many of IDLE_FDS the server still holds open (the others it has closed:
# EOF). A socket still in the listen backlog also counts as open.
count_idle_open() {
  local fd rc n=0
  for fd in "${IDLE_FDS[@]}"; do
    set +e
    read -r -t 0.2 -u "$fd" _
    rc=$?
    set -e
    ((rc > 128)) && n=$((n + 1))
  done
  echo "$n"
}
# idle_open_settles N: count_idle_open until it is N (the server may still be accepting the
# backlog, and a socket waiting there looks open); prints the last count.
idle_open_settles() {
  local n i
  for ((i = 0; i < 10; i++)); do
    n="$(count_idle_open)"
    ((n <= $1)) && break
    sleep 0.3
  done
  echo "$n"
}
# get_from ADDRESS PATH: a GET from source ADDRESS; sets STATUS ("000" when refused or timed out).
get_from() {
  set +e
  STATUS="$(curl -sS -o "$BODY" -w '%{http_code}' --max-time 5 --interface "$1" \
    -H "Authorization: Bearer $TOKEN" "$BASE$2" 2>/dev/null)"
  set -e
  [[ -n "$STATUS" ]] || STATUS=000
}
rejected_metric() {
  get_from 127.0.0.2 /metrics
  [[ "$STATUS" == 200 ]] || fail "/metrics from 127.0.0.2: HTTP $STATUS"
  local v
  v="$(grep "^safetune_http_rejected_total{reason=\"$1\"}" "$BODY" | awk '{print $2}')"
  echo "${v:-0}"
}

# --- one client over its cap does not lock out another -----------------------------------------
start_server --max-connections-per-client 8 --read-timeout-ms 120000
log_has '"msg":"--max-connections lowered to fit the open-file limit"'
open_idle 150
get_from 127.0.0.2 /healthz
expect_status 200
req POST /v1/sessions '{"model_type":"admets","subject_id":"conn-rat"}' --interface 127.0.0.2
expect_status 201
S="$(jbody .id)"
expect_eq "$(idle_open_settles 8)" 8 "idle sockets from 127.0.0.1 that the server holds"
get_from 127.0.0.1 /healthz
expect_eq "$STATUS" 000 "a ninth connection from 127.0.0.1 is refused"
expect_eq "$(rejected_metric client_connection_limit)" 143 "refusals counted (142 idle + 1 curl)"
lines="$(grep -c 'connection refused: the client is at --max-connections-per-client' "$SERVER_ERR")"
((lines >= 1 && lines <= 2)) || fail "$lines log lines for 143 refusals (bounded volume expected)"
ok
close_idle
for ((i = 0; i < 100; i++)); do
  get_from 127.0.0.1 /healthz
  [[ "$STATUS" == 200 ]] && break
  sleep 0.05
done
expect_eq "$STATUS" 200 "127.0.0.1 is served again once its idle sockets are gone"
stop_server
expect_eq "$EXIT_CODE" 0 "graceful exit"

# --- the global cap: N + 100 idle sockets, then the server keeps serving ------------------------
start_server --max-connections 20 --max-connections-per-client 20 --read-timeout-ms 120000
open_idle 120
expect_eq "$(idle_open_settles 20)" 20 "idle sockets the server holds at --max-connections 20"
get_from 127.0.0.2 /healthz
expect_eq "$STATUS" 000 "at the global cap, new connections are refused"
lines="$(grep -c 'connection refused: the server is at --max-connections' "$SERVER_ERR")"
((lines >= 1 && lines <= 2)) || fail "$lines log lines for 101 refusals (bounded volume expected)"
ok
close_idle
for ((i = 0; i < 100; i++)); do
  get_from 127.0.0.2 /healthz
  [[ "$STATUS" == 200 ]] && break
  sleep 0.05
done
expect_eq "$STATUS" 200 "served again once the idle sockets are closed"
for ((i = 0; i < 30; i++)); do
  get_from 127.0.0.1 "/v1/sessions/$S"
  [[ "$STATUS" == 200 ]] || fail "request $i after the flood: HTTP $STATUS"
done
ok
expect_eq "$(rejected_metric connection_limit)" 101 "refusals at the global cap counted (100 idle + 1 curl)"
kill -0 "$SERVER_PID" 2>/dev/null || fail "the server died"
ok
stop_server
expect_eq "$EXIT_CODE" 0 "graceful exit after the flood"
finish
