#!/usr/bin/env bash
# The operations path is apart from clinical traffic: while unauthenticated clients flood
# /readyz and /metrics, authenticated observation POSTs never get 503. Those routes run on the
# network thread and read the storage probe's cached state, so they take no worker slot and no
# database lock (before, 79-89 % of the POSTs got 503). One worker and a queue of two make the
# old behaviour fail at once. Bounded: a fixed number of flood requests, 127.0.0.1 only.
source "$(dirname "$0")/lib.sh" "$1"

start_server --workers 1 --queue-limit 2 --quiet
S="$(create_session rat-flood)"
OBS='{"setting":{"amplitude":0.5},"outcome":{"ds":0.3},"status":"completed"}'

# Each flooder runs rounds of one curl with 400 URLs over 4 parallel keep-alive connections,
# until the POSTs are done (at most 300 rounds).
for ((i = 0; i < 200; i++)); do
  printf 'url = "%s/readyz"\noutput = "/dev/null"\nurl = "%s/metrics"\noutput = "/dev/null"\n' "$BASE" "$BASE"
done >"$WORK/flood.cfg"
flooder() {
  local r
  for ((r = 0; r < 300; r++)); do
    [[ -e "$WORK/stop" ]] && return 0
    curl -s --no-progress-meter --parallel --parallel-max 4 --max-time 120 -K "$WORK/flood.cfg" || true
  done
  touch "$WORK/flood-exhausted"
}
FLOOD_PIDS=()
for ((f = 0; f < 2; f++)); do
  flooder &
  FLOOD_PIDS+=($!)
  ALL_PIDS+=($!)
done
# Bounded wait until the flood is on (the server has answered some of it).
for ((i = 0; i < 100; i++)); do
  req GET /metrics
  n="$(grep -E '^safetune_http_requests_total\{method="GET",route="/readyz",status="200"\}' "$BODY" | awk '{print $2}' || true)"
  [[ -n "$n" && "$n" -ge 200 ]] && break
  sleep 0.05
done
[[ -n "$n" && "$n" -ge 200 ]] || fail "the flood did not start (/readyz answered ${n:-0} times)"
ok

codes="$WORK/codes"
: >"$codes"
for ((i = 1; i <= 60; i++)); do
  req POST "/v1/sessions/$S/observations" "$OBS"
  echo "$STATUS" >>"$codes"
done
# The flood must still have been running when the last POST was answered.
[[ ! -e "$WORK/flood-exhausted" ]] || fail "the flood was over before the POSTs were (make it longer)"
ok
touch "$WORK/stop"
for pid in "${FLOOD_PIDS[@]}"; do wait "$pid" 2>/dev/null || true; done

expect_eq "$(grep -vc '^201$' "$codes" || true)" 0 "observation POSTs not answered 201 during the flood ($(sort "$codes" | uniq -c | tr '\n' ' '))"
req GET /metrics
grep -Eq '^safetune_http_rejected_total\{reason="pool_full"\}' "$BODY" &&
  fail "the pool was full during the flood: $(grep rejected_total "$BODY")"
ok
flood="$(grep -E '^safetune_http_requests_total\{method="GET",route="/(readyz|metrics)",status="200"\}' "$BODY" | awk '{s += $2} END {print s}' || true)"
echo "info: $flood flood requests answered while 60 POSTs were served" >&2
req GET "/v1/sessions/$S"
expect_json .observation_count 60
finish
