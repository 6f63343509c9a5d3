#!/usr/bin/env bash
# Soak benchmark (issue 14; not a test, never run by ctest): 32 keep-alive clients with a mixed
# clinical load (reads, durable observation writes, suggestions) against one `safetune serve` for
# 10 minutes, sampling the server's RSS every 10 s. Passes (exit 0) when
#   - no 5xx other than 503 with Retry-After (the documented back-pressure answer),
#   - nothing acknowledged is lost: every observation answered 201 is in the database after a
#     kill -9 at the end (rows >= acknowledged; at most CONNECTIONS more, the in-flight ones),
#   - integrity_check is ok, and
#   - RSS is flat: the last sample is at most 20 % (and 16 MB) above the sample at 2 minutes.
#
#   tests/bench/server/soak.sh build/release/safetune                  # 10 min, 32 clients
#   DURATION=60s tests/bench/server/soak.sh build/release/safetune     # a short run
#
# Prints one JSON object; with OUT=FILE also writes a markdown report there.
set -euo pipefail

SAFETUNE="${1:?usage: $0 PATH/TO/safetune}"
HERE="$(cd "$(dirname "$0")" && pwd)"
DURATION="${DURATION:-600s}"
CONNECTIONS="${CONNECTIONS:-32}"
SESSIONS="${SESSIONS:-8}"
SERVER_FLAGS="${SERVER_FLAGS:-}"
OUT="${OUT:-}"
for tool in wrk curl jq sqlite3; do
  command -v "$tool" >/dev/null || { echo "$tool is required (docker/install-deps.sh)" >&2; exit 2; }
done

WORK="$(mktemp -d "${TMPDIR:-/tmp}/safetune-soak.XXXXXX")"
SERVER_PID=""
SAMPLER_PID=""
cleanup() {
  [[ -n "$SAMPLER_PID" ]] && kill "$SAMPLER_PID" 2>/dev/null || true
  if [[ -n "$SERVER_PID" ]] && kill -9 "$SERVER_PID" 2>/dev/null; then wait "$SERVER_PID" 2>/dev/null || true; fi
  rm -rf "$WORK"
}
trap cleanup EXIT

DB="$WORK/soak.db"
"$SAFETUNE" migrate --db "$DB" >/dev/null
export SAFETUNE_TOKEN="$("$SAFETUNE" token create --db "$DB" --name soak | grep '^st_' | head -n 1)"
[[ "$SAFETUNE_TOKEN" == st_* ]] || { echo "could not create a token" >&2; exit 1; }

# --rate-limit 0: all 32 clients share one token, and the soak measures the server under their
# whole load, far above the default per-principal rate (200/s); SERVER_FLAGS may set another.
# shellcheck disable=SC2086
"$SAFETUNE" serve --db "$DB" --listen 127.0.0.1:0 --quiet --rate-limit 0 $SERVER_FLAGS \
  >"$WORK/server.out" 2>"$WORK/server.err" &
SERVER_PID=$!
PORT=""
for ((i = 0; i < 300; i++)); do
  PORT="$(grep '"msg":"listening"' "$WORK/server.err" 2>/dev/null | head -n 1 | jq -r .port 2>/dev/null || true)"
  [[ -n "$PORT" && "$PORT" != null ]] && break
  kill -0 "$SERVER_PID" 2>/dev/null || { cat "$WORK/server.err" >&2; exit 1; }
  sleep 0.05
done
[[ -n "$PORT" && "$PORT" != null ]] || { echo "server did not start" >&2; exit 1; }
BASE="http://127.0.0.1:$PORT"
H=(-sS -H "Authorization: Bearer $SAFETUNE_TOKEN" -H 'Content-Type: application/json')

# Sessions with three seed observations each, so suggestions are answered from the start.
ids=()
for ((s = 0; s < SESSIONS; s++)); do
  id="$(curl "${H[@]}" -d "{\"model_type\":\"admets\",\"subject_id\":\"soak-$s\",\"seed\":$s}" \
    "$BASE/v1/sessions" | jq -r .id)"
  [[ "$id" == ses_* ]] || { echo "could not create a session" >&2; exit 1; }
  for a in 0 0.5 1; do
    curl "${H[@]}" -o /dev/null -d "{\"setting\":{\"amplitude\":$a},\"outcome\":{\"ds\":0.2},\"status\":\"completed\"}" \
      "$BASE/v1/sessions/$id/observations"
  done
  ids+=("$id")
done
SEEDED="$(sqlite3 "$DB" 'SELECT count(*) FROM observations')"
export SAFETUNE_SESSIONS="$(IFS=,; echo "${ids[*]}")"

# RSS every 10 s, in kB.
( while kill -0 "$SERVER_PID" 2>/dev/null; do
    awk '/^VmRSS/ {print $2}' "/proc/$SERVER_PID/status" 2>/dev/null || true
    sleep 10
  done ) >"$WORK/rss.txt" &
SAMPLER_PID=$!

LOAD_BEFORE="$(cut -d' ' -f1-3 /proc/loadavg)"
echo "soak: $CONNECTIONS clients for $DURATION on $SESSIONS sessions ($BASE)" >&2
wrk -t1 -c"$CONNECTIONS" -d"$DURATION" --timeout 10s -s "$HERE/soak.lua" "$BASE" >"$WORK/wrk.txt" 2>&1 || true
kill "$SAMPLER_PID" 2>/dev/null || true
SAMPLER_PID=""
RESULT="$(sed -n 's/^SOAK //p' "$WORK/wrk.txt")"
[[ -n "$RESULT" ]] || { cat "$WORK/wrk.txt" >&2; echo "wrk printed no result" >&2; exit 1; }

# A power cut right after the load: what was acknowledged must be on disk.
kill -9 "$SERVER_PID"
wait "$SERVER_PID" 2>/dev/null || true
SERVER_PID=""
ROWS="$(sqlite3 "$DB" 'SELECT count(*) FROM observations')"
INTEGRITY="$(sqlite3 "$DB" 'PRAGMA integrity_check')"
mapfile -t RSS <"$WORK/rss.txt"
RSS_2MIN="${RSS[12]:-${RSS[$(( ${#RSS[@]} / 2 ))]:-0}}"
RSS_LAST="${RSS[-1]:-0}"

SUMMARY="$(jq -n --argjson r "$RESULT" --argjson rows "$ROWS" --argjson seeded "$SEEDED" \
  --arg integrity "$INTEGRITY" --argjson rss "$(printf '%s\n' "${RSS[@]}" | jq -s .)" \
  --argjson rss2 "$RSS_2MIN" --argjson rsslast "$RSS_LAST" --argjson conns "$CONNECTIONS" \
  --arg load "$LOAD_BEFORE" --arg machine "$(nproc) vCPU $(awk -F': ' '/model name/ {print $2; exit}' /proc/cpuinfo)" \
  '$r + {stored_observations: ($rows - $seeded), integrity: $integrity, rss_kb: $rss,
         load_before: $load, machine: $machine,
         lost: ([0, $r.acked_observations - ($rows - $seeded)] | max),
         rss_flat: ($rsslast <= ([$rss2 * 1.2, $rss2 + 16384] | max)),
         pass: ($r.s5xx_other == 0 and $r.s503_without_retry_after == 0
                and ($rows - $seeded) >= $r.acked_observations
                and ($rows - $seeded) - $r.acked_observations <= $conns
                and $integrity == "ok"
                and $rsslast <= ([$rss2 * 1.2, $rss2 + 16384] | max))}')"
echo "$SUMMARY"
if [[ -n "$OUT" ]]; then
  {
    echo "# Soak benchmark"
    echo
    echo "Measured by \`tests/bench/server/soak.sh\` on $(date -u +%Y-%m-%d) (UTC): $CONNECTIONS keep-alive"
    echo "clients, $DURATION, $SESSIONS sessions, serve flags \`--rate-limit 0${SERVER_FLAGS:+ $SERVER_FLAGS}\`, wrk on the same cores."
    echo
    echo '```json'
    echo "$SUMMARY" | jq .
    echo '```'
  } >"$OUT"
fi
[[ "$(jq -r .pass <<<"$SUMMARY")" == true ]]
