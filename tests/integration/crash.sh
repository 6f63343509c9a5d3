#!/usr/bin/env bash
# The crash test: three clients stream observations with Idempotency-Keys; the server is killed
# with SIGKILL mid-stream and restarted on the same database. Then:
#   - PRAGMA integrity_check is ok (right after the kill, before any restart);
#   - every observation acknowledged with a 2xx is present exactly once, with the acknowledged id;
#   - nothing unacknowledged is present except requests in flight at the kill (at most one per
#     client);
#   - re-sending every unacknowledged observation with its key works (201, or 200 with the stored
#     id for one that was committed but whose answer was lost), after which the session holds
#     exactly one observation per key with seq 1..N.
source "$(dirname "$0")/lib.sh" "$1"
command -v sqlite3 >/dev/null || { echo "sqlite3 (CLI) is required" >&2; exit 2; }

CLIENTS=3
PER_CLIENT=100
TOTAL=$((CLIENTS * PER_CLIENT))

start_server --quiet --workers 2
S="$(create_session crash-rat)"

CLIENT_PIDS=()
for ((c = 0; c < CLIENTS; c++)); do
  : >"$WORK/acks.$c"
  observation_client "$WORK/acks.$c" "$BASE" "$S" crash $((c * PER_CLIENT + 1)) \
    $(((c + 1) * PER_CLIENT)) &
  CLIENT_PIDS+=($!)
  ALL_PIDS+=($!)
done

# Kill once about a quarter of the stream is acknowledged (bounded wait).
target=$((TOTAL / 4))
for ((t = 0; t < 300; t++)); do
  acked="$(cat "$WORK"/acks.* | grep -c ' 2')" || true
  [[ $acked -ge $target ]] && break
  sleep 0.1
done
[[ $acked -ge $target ]] || fail "only $acked observations acknowledged in 30 s"
kill_server
for pid in "${CLIENT_PIDS[@]}"; do
  set +e
  wait "$pid"
  set -e
done

cat "$WORK"/acks.* >"$WORK/acks"
ACKED="$(awk '$2 ~ /^2/' "$WORK/acks" | wc -l)"
UNANSWERED="$(awk '$2 !~ /^2/' "$WORK/acks" | wc -l)"
echo "killed after $ACKED acknowledged observations ($UNANSWERED requests unanswered)"
[[ $ACKED -lt $TOTAL ]] || fail "the stream finished before the kill; nothing was tested"
ok
# Every acknowledgment before the kill was a creation (no client repeated a key).
expect_eq "$(awk '$2 ~ /^2/ && $2 != "201"' "$WORK/acks" | wc -l)" 0 "non-201 acknowledgments"

# The database file is consistent after the kill, before anything repairs it.
expect_eq "$(sqlite3 "$DB" 'PRAGMA integrity_check')" ok "integrity_check after SIGKILL"
expect_eq "$(sqlite3 "$DB" 'PRAGMA foreign_key_check' | wc -l)" 0 "foreign key violations"

start_server --quiet

# All observations of the session, through pagination.
list_all() {
  : >"$WORK/stored"
  local tok="" pages=0
  while :; do
    req GET "/v1/sessions/$S/observations?page_size=200${tok:+&page_token=$tok}"
    expect_status 200
    jq -r '.items[] | "\(.idempotency_key) \(.id) \(.seq)"' "$BODY" >>"$WORK/stored"
    tok="$(jbody '.next_page_token // empty')"
    pages=$((pages + 1))
    [[ -z "$tok" ]] && break
    [[ $pages -lt 20 ]] || fail "pagination does not end"
  done
}
list_all

# No key twice.
expect_eq "$(cut -d' ' -f1 "$WORK/stored" | sort | uniq -d | wc -l)" 0 "duplicated keys after restart"
# Every acknowledged observation is there, with the id it was acknowledged with.
missing="$(awk 'NR == FNR { have[$1 " " $2] = 1; next }
                $2 ~ /^2/ && !(("crash-" $1 " " $3) in have) { n++; print "acknowledged crash-" $1 " (" $3 ") is missing" > "/dev/stderr" }
                END { print n + 0 }' "$WORK/stored" "$WORK/acks")"
expect_eq "$missing" 0 "acknowledged observations missing after the crash"
# Stored but never acknowledged: only requests in flight at the kill, at most one per client.
extra=$(($(wc -l <"$WORK/stored") - ACKED))
[[ $extra -ge 0 && $extra -le $CLIENTS ]] || fail "$extra stored observations were never acknowledged"
ok
req GET "/v1/sessions/$S"
expect_json '.observation_count' "$(wc -l <"$WORK/stored")"

# Re-send every observation not acknowledged (including those never sent) with its key.
declare -A ACKED_ID=()
while read -r i code id; do
  [[ "$code" == 2* ]] && ACKED_ID[$i]="$id"
done <"$WORK/acks"
declare -A STORED_ID=()
while read -r key id seq; do STORED_ID[${key#crash-}]="$id"; done <"$WORK/stored"
# One curl process for all of them (one keep-alive connection): each transfer writes its body to
# re.I and "I STATUS" to the summary.
: >"$WORK/resend.cfg"
for ((i = 1; i <= TOTAL; i++)); do
  [[ -n "${ACKED_ID[$i]:-}" ]] && continue
  [[ -s "$WORK/resend.cfg" ]] && echo next >>"$WORK/resend.cfg"
  observation_body "$i"
  printf '%s\n' "url = \"$BASE/v1/sessions/$S/observations\"" 'request = "POST"' \
    "header = \"Authorization: Bearer $TOKEN\"" 'header = "Content-Type: application/json"' \
    "header = \"Idempotency-Key: crash-$i\"" "data-binary = \"${OBS_BODY//\"/\\\"}\"" \
    "output = \"$WORK/re.$i\"" "write-out = \"$i %{http_code}\\n\"" >>"$WORK/resend.cfg"
done
curl -sS --max-time 60 -K "$WORK/resend.cfg" >"$WORK/resend.out" || fail "re-send curl failed"
created=0
replayed=0
while read -r i code; do
  line="$(<"$WORK/re.$i")"
  id="-"
  [[ "$line" =~ \"id\":\"(obs_[0-9a-f]+)\" ]] && id="${BASH_REMATCH[1]}"
  if [[ -n "${STORED_ID[$i]:-}" ]]; then
    expect_eq "$code" 200 "re-send of committed crash-$i"
    expect_eq "$id" "${STORED_ID[$i]}" "id of re-sent committed crash-$i"
    replayed=$((replayed + 1))
  else
    expect_eq "$code" 201 "re-send of uncommitted crash-$i"
    created=$((created + 1))
  fi
done <"$WORK/resend.out"
expect_eq "$((created + replayed + ACKED))" "$TOTAL" "re-sent plus acknowledged"
expect_eq "$replayed" "$extra" "replays of committed-but-unacknowledged observations"
# A repeat of an acknowledged one returns the acknowledged id.
first_acked="$(awk '$2 ~ /^2/ {print $1; exit}' "$WORK/acks")"
observation_body "$first_acked"
req POST "/v1/sessions/$S/observations" "$OBS_BODY" -H "Idempotency-Key: crash-$first_acked"
expect_status 200
expect_json .id "\"${ACKED_ID[$first_acked]}\""

list_all
expect_eq "$(wc -l <"$WORK/stored")" "$TOTAL" "observations after the re-send"
expect_eq "$(cut -d' ' -f1 "$WORK/stored" | sort -u | wc -l)" "$TOTAL" "distinct keys after the re-send"
expect_eq "$(cut -d' ' -f3 "$WORK/stored" | tr '\n' ' ')" "$(seq 1 "$TOTAL" | tr '\n' ' ')" "seq after the re-send"

stop_server
expect_eq "$EXIT_CODE" 0 "exit code after SIGTERM"
expect_eq "$(sqlite3 "$DB" 'PRAGMA integrity_check')" ok "integrity_check at the end"
expect_eq "$(sqlite3 "$DB" "SELECT count(*) FROM observations WHERE session_id = '$S'")" "$TOTAL" "rows in the file"
expect_eq "$(sqlite3 "$DB" "SELECT count(*) FROM audit_log WHERE action = 'observation.create'")" "$TOTAL" "audited observation creates"

finish
