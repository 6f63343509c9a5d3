#!/usr/bin/env bash
# Two `safetune serve` replicas on one PostgreSQL (issue 18): clients stream observations with
# Idempotency-Keys into one session through both replicas while others ask both for its
# suggestion; replica A is killed with SIGKILL mid-stream and B keeps serving. Then, read from
# PostgreSQL itself:
#   - every observation acknowledged with a 2xx (by either replica) is present exactly once,
#     with the acknowledged id, and nothing else is present but requests in flight at the kill;
#   - seq is 1..N without a gap or a repeat, whatever replica wrote it;
#   - the session never held more than one pending suggestion (the partial unique index would
#     have failed the second with a 500, which the askers count as a failure), and every ask
#     answered 2xx (or 000/503 on A at the kill);
#   - re-sending every unacknowledged observation through B works (201, or 200 with the stored
#     id), after which the session holds exactly one observation per key.
source "$(dirname "$0")/lib.sh" "$1"

start_postgres
command -v psql >/dev/null || { echo "psql (postgresql-client) is required" >&2; exit 2; }
sql() { psql "$PG_URL" -XAtq -v ON_ERROR_STOP=1 -c "$1"; }

CLIENTS=4   # observation clients, alternating replicas
PER_CLIENT=60
TOTAL=$((CLIENTS * PER_CLIENT))

DB="$PG_URL" start_server --quiet --workers 2 --first-token-file "$WORK/admin-token"
A_BASE="$BASE"
A_PID="$SERVER_PID"
[[ -n "$TOKEN" ]] || fail "replica A issued no first token"
DB="$PG_URL" start_server --quiet --workers 2 --first-token-file "$WORK/admin-token-b"
B_BASE="$BASE"
[[ ! -s "$WORK/admin-token-b" ]] || fail "replica B issued a second first token"
ok
BASE="$A_BASE"
S="$(create_session replica-rat '"policy":"bao"')"

# asker K BASE: asks for the session's suggestion until the observation clients are done; logs
# each status to asks.K (409 history_changed is an answer: the history moved under it).
asker() {
  local k=$1 base=$2 code
  while [[ ! -f "$WORK/done" ]]; do
    code="$(curl -s -o /dev/null -w '%{http_code}' --max-time 20 -X POST \
      -H "Authorization: Bearer $TOKEN" "$base/v1/sessions/$S/suggestions" 2>/dev/null)" ||
      code="000"
    echo "$code" >>"$WORK/asks.$k"
    [[ "$code" == 000 ]] && break
  done
}

CLIENT_PIDS=()
for ((c = 0; c < CLIENTS; c++)); do
  : >"$WORK/acks.$c"
  base="$A_BASE"
  ((c % 2 == 1)) && base="$B_BASE"
  observation_client "$WORK/acks.$c" "$base" "$S" rep $((c * PER_CLIENT + 1)) \
    $(((c + 1) * PER_CLIENT)) &
  CLIENT_PIDS+=($!)
  ALL_PIDS+=($!)
done
: >"$WORK/asks.a"
: >"$WORK/asks.b"
asker a "$A_BASE" &
ASKER_A=$!
asker b "$B_BASE" &
ASKER_B=$!
ALL_PIDS+=("$ASKER_A" "$ASKER_B")

target=$((TOTAL / 4))
for ((t = 0; t < 600; t++)); do
  acked="$(cat "$WORK"/acks.* | grep -c ' 2')" || true
  [[ $acked -ge $target ]] && break
  sleep 0.1
done
[[ $acked -ge $target ]] || fail "only $acked observations acknowledged in 60 s"
kill -9 "$A_PID"
set +e
wait "$A_PID" 2>/dev/null
for pid in "${CLIENT_PIDS[@]}"; do wait "$pid"; done
set -e
touch "$WORK/done"
set +e
wait "$ASKER_A" "$ASKER_B"
set -e

cat "$WORK"/acks.* >"$WORK/acks"
ACKED="$(awk '$2 ~ /^2/' "$WORK/acks" | wc -l)"
UNANSWERED="$(awk '$2 !~ /^2/' "$WORK/acks" | wc -l)"
echo "replica A killed; $ACKED observations acknowledged, $UNANSWERED unanswered"
[[ $ACKED -lt $TOTAL ]] || fail "the stream finished before the kill; nothing was tested"
expect_eq "$(awk '$2 ~ /^2/ && $2 != "201"' "$WORK/acks" | wc -l)" 0 "non-201 acknowledgments"
# B's clients ran to the end.
for ((c = 1; c < CLIENTS; c += 2)); do
  expect_eq "$(awk '$2 == "201"' "$WORK/acks.$c" | wc -l)" "$PER_CLIENT" "replica B client $c"
done
# Every ask answered (A's last one may have died with A).
bad="$(cat "$WORK/asks.b" | grep -vcE '^(200|201|409)$')" || true
expect_eq "$bad" 0 "replica B asks not answered 2xx/409: $(sort "$WORK/asks.b" | uniq -c | tr '\n' ' ')"
bad="$(grep -vcE '^(200|201|409|000|503)$' "$WORK/asks.a")" || true
expect_eq "$bad" 0 "replica A asks: $(sort "$WORK/asks.a" | uniq -c | tr '\n' ' ')"
asked="$(cat "$WORK"/asks.* | grep -cE '^20[01]$')" || true
[[ $asked -gt 0 ]] || fail "no ask was answered: nothing raced"
ok

# Acknowledged observations: present exactly once, with their ids.
sql "SELECT idempotency_key || ' ' || id FROM observations WHERE session_id = '$S'" |
  sort >"$WORK/stored"
awk '$2 ~ /^2/ {print "rep-" $1 " " $3}' "$WORK/acks" | sort >"$WORK/acked"
missing="$(comm -23 "$WORK/acked" "$WORK/stored" | wc -l)"
expect_eq "$missing" 0 "acknowledged observations missing or with another id"
expect_eq "$(cut -d' ' -f1 "$WORK/stored" | uniq -d | wc -l)" 0 "keys stored twice"
extra="$(comm -13 "$WORK/acked" "$WORK/stored" | wc -l)"
[[ $extra -le $UNANSWERED ]] || fail "$extra stored observations were never acknowledged (> $UNANSWERED in flight)"
ok
expect_eq "$(sql "SELECT count(*) FROM (SELECT seq FROM observations WHERE session_id = '$S' \
  GROUP BY seq HAVING count(*) > 1) d")" 0 "seq repeated"
n="$(sql "SELECT count(*) FROM observations WHERE session_id = '$S'")"
expect_eq "$(sql "SELECT max(seq) FROM observations WHERE session_id = '$S'")" "$n" "seq 1..N"
expect_eq "$(sql "SELECT count(*) <= 1 FROM suggestions WHERE session_id = '$S' AND state = 'pending'")" \
  t "at most one pending suggestion"
expect_eq "$(sql "SELECT count(*) FROM observations o WHERE session_id = '$S' AND NOT EXISTS \
  (SELECT 1 FROM audit_log a WHERE a.resource = o.id AND a.action = 'observation.create')")" 0 \
  "observations without their audit row"

# Re-send everything unacknowledged through B: each is stored once.
BASE="$B_BASE"
while read -r i code _; do
  [[ "$code" == 2* ]] && continue
  observation_body "$i"
  req POST "/v1/sessions/$S/observations" "$OBS_BODY" -H "Idempotency-Key: rep-$i"
  [[ "$STATUS" == 201 || "$STATUS" == 200 ]] || fail "re-send rep-$i: HTTP $STATUS"
done <"$WORK/acks"
ok
sent="$(awk '{print $1}' "$WORK/acks" | sort -u | wc -l)"
expect_eq "$(sql "SELECT count(DISTINCT idempotency_key) FROM observations WHERE session_id = '$S'")" \
  "$sent" "one observation per key sent"
expect_eq "$(sql "SELECT count(*) FROM observations WHERE session_id = '$S'")" "$sent" \
  "no duplicates after re-sending"
finish
