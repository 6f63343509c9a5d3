#!/usr/bin/env bash
# Latency of POST /v1/sessions/{id}/suggestions over HTTP with 30 observations (a benchmark, not a
# test; ctest never runs it).
#
#   tests/bench/server/suggest_latency.sh build/release/safetune            # meta, 300 asks
#   POLICY=bao ASKS=200 tests/bench/server/suggest_latency.sh build/release/safetune
#   MODEL_TYPE=aircraft ASKS=100 tests/bench/server/suggest_latency.sh build/release/safetune
#   MODEL_TYPE=aircraft POLICY=uncertainty ASKS=100 tests/bench/server/suggest_latency.sh ...
#
# MODEL_TYPE=aircraft (default policy meta, the shipped network): one session of the default
# configuration (T = 2 held actions of 0.2 s) on a GTM T2 with 5 % of the left wing tip off; the
# OBSERVATIONS (30) told decisions are seeded excitations of up to ±0.15 half range about the
# trim flown open loop by `safetune sim aircraft run` (60 transitions), and every ask carries
# the state after the first decision (near the trim; by the end of the open-loop history the
# aircraft has rolled out of the sphere, where every ask would be 409 no_safe_setting). The ask/abort loop is the same (an abort counts as an observation, so each ask's
# seed differs and the MILP is solved afresh).
# Starts `safetune serve --quiet` on 127.0.0.1:0 over a fresh temporary database (the integration
# tests' lib.sh), creates one ADMETS session with the chosen policy, tells it OBSERVATIONS (30)
# completed observations — the seeds 0, 0.5, 1 V, then amplitudes drawn on the 0.05 V grid in
# [0, 2.5] V, scored by the synthetic-rat curve of algorithm.md §5 (d0 0.6, d∞ −0.4, a_thr 2.6 V,
# w 0.4 V) plus seeded N(0, 0.15²) noise — then repeats
#     ask  POST /v1/sessions/{id}/suggestions         <- timed: a full GP fit + policy (+ MILP)
#     end  POST /v1/sessions/{id}/observations aborted <- untimed: consumes the suggestion
# so every timed ask computes and durably stores a new suggestion from the same data (an aborted
# observation carries no outcome). Timing is curl's time_total (one loopback connection per
# request, so it includes the TCP connect, ~0.1 ms). Prints JSON: p50/p90/p99/max of the HTTP
# latency and of the server-side timings the provenance reports, the server's CPU time per
# (ask + abort) pair from /proc, and the load average before and after.
set -euo pipefail
HERE="$(cd "$(dirname "$0")" && pwd)"
source "$HERE/../../integration/lib.sh" "$1"
MODEL_TYPE="${MODEL_TYPE:-admets}"
POLICY="${POLICY:-meta}"
ASKS="${ASKS:-300}"
WARMUP="${WARMUP:-5}"
OBSERVATIONS="${OBSERVATIONS:-30}"
SEED="${SEED:-1000}"

start_server --quiet
req POST /v1/sessions "{\"model_type\":\"$MODEL_TYPE\",\"subject_id\":\"bench\",\"policy\":\"$POLICY\"}"
expect_status 201
SID="$(jq -r .id "$BODY")"
ASK_BODY=""

if [[ "$MODEL_TYPE" == aircraft ]]; then
  "$SAFETUNE" sim aircraft trim --json >"$WORK/trim.json"
  # The schedule: 2 held actions per decision, seeded, each a step object plus its start time.
  awk -v n="$OBSERVATIONS" -v seed="$SEED" -v te="$(jq .elevator_deg "$WORK/trim.json")" \
      -v ta="$(jq .aileron_deg "$WORK/trim.json")" -v tr="$(jq .rudder_deg "$WORK/trim.json")" \
      -v tt="$(jq .throttle_pct "$WORK/trim.json")" 'BEGIN {
    srand(seed); printf "[";
    for (k = 0; k < 2 * n; k++) {
      t = (k == 0) ? 0 : k * 0.2 - 0.025;
      printf "%s{\"elevator_deg\": %.10f, \"aileron_deg\": %.10f, \"rudder_deg\": %.10f, \"throttle_pct\": %.10f, \"t_s\": %.3f}",
        (k ? "," : ""), te + 19 * 0.15 * (2 * rand() - 1), ta + 20 * 0.15 * (2 * rand() - 1),
        tr + 30 * 0.15 * (2 * rand() - 1), tt + 32 * 0.15 * (2 * rand() - 1), t;
    }
    print "]" }' >"$WORK/schedule.json"
  "$SAFETUNE" sim aircraft run --damage '{"wing_tip": {"fraction": 0.05}}' \
    --controls "$WORK/schedule.json" --seconds "$(awk -v n="$OBSERVATIONS" 'BEGIN { printf "%.2f", n * 0.4 }')" \
    --json >"$WORK/run.json"
  [[ "$(jq .ok "$WORK/run.json")" == true ]] || fail "the plant stopped: $(jq -r .message "$WORK/run.json")"
  for ((d = 0; d < OBSERVATIONS; d++)); do
    req POST "/v1/sessions/$SID/observations" "$(jq -c --argjson d "$d" --slurpfile sch "$WORK/schedule.json" '
        .observations as $o |
        {setting: {steps: [$sch[0][2 * $d, 2 * $d + 1] | del(.t_s)]},
         outcome: {states: [range(0; 3) | (2 * $d + .) * 4 | . as $r | $o | with_entries(.value = .value[$r])]},
         status: "completed"}' "$WORK/run.json")"
    expect_status 201
  done
  # The ask's state: the one after the first decision (0.4 s), near the trim. Open loop, the
  # damaged aircraft has rolled out of the sphere by the end of the history, where every rule
  # answers no_safe_setting, which times the refit but not the decision.
  ASK_BODY="$(jq -c '{state: (.observations | with_entries(.value = .value[8]))}' "$WORK/run.json")"
else

# The observations: "amplitude ds" lines, deterministic for SEED.
awk -v n="$OBSERVATIONS" -v seed="$SEED" 'BEGIN {
  srand(seed);
  for (i = 0; i < n; i++) {
    if (i < 3) a = 0.5 * i; else a = int(rand() * 50 + 0.5) * 0.05;
    u1 = rand(); if (u1 < 1e-12) u1 = 1e-12; u2 = rand();
    noise = 0.15 * sqrt(-2 * log(u1)) * cos(6.283185307179586 * u2);
    ds = 0.6 - (0.6 + 0.4) / (1 + exp(-(a - 2.6) / 0.4)) + noise;
    if (ds > 1) ds = 1; if (ds < -1) ds = -1;
    printf "%.2f %.6f\n", a, ds;
  }}' >"$WORK/observations"
while read -r a ds; do
  req POST "/v1/sessions/$SID/observations" \
    "{\"setting\":{\"amplitude\":$a},\"outcome\":{\"ds\":$ds},\"status\":\"completed\"}"
  expect_status 201
done <"$WORK/observations"
fi

server_cpu_ticks() { awk '{ split($0, p, ") "); split(p[2], f, " "); print f[12] + f[13] }' \
  "/proc/$SERVER_PID/stat"; }
load_before="$(cut -d' ' -f1-3 /proc/loadavg)"
ticks_before="$(server_cpu_ticks)"
: >"$WORK/timings"
for ((i = 0; i < ASKS + WARMUP; i++)); do
  if [[ -n "$ASK_BODY" ]]; then
    http_s="$(curl -sS -o "$BODY" -w '%{http_code} %{time_total}' -X POST \
      -H "Authorization: Bearer $TOKEN" -H "Content-Type: application/json" --data-binary "$ASK_BODY" \
      "$BASE/v1/sessions/$SID/suggestions")"
  else
    http_s="$(curl -sS -o "$BODY" -w '%{http_code} %{time_total}' -X POST \
      -H "Authorization: Bearer $TOKEN" "$BASE/v1/sessions/$SID/suggestions")"
  fi
  if [[ "$MODEL_TYPE" == aircraft && "${http_s%% *}" == 409 ]]; then
    # no_safe_setting is an answer (timed), but there is no suggestion to abort.
    ((i >= WARMUP)) && echo "${http_s#* }" | awk '{ printf "%.3f\t-1\t-1\t-1\t-1\n", $1 * 1000 }' >>"$WORK/timings"
    NO_SAFE=$((${NO_SAFE:-0} + 1))
    continue
  fi
  [[ "${http_s%% *}" == 201 ]] || fail "ask $i answered ${http_s%% *}: $(head -c 500 "$BODY")"
  if ((i >= WARMUP)); then
    jq -r --arg t "${http_s#* }" '[($t | tonumber) * 1000, .provenance.timing_ms.total,
        .provenance.timing_ms.fit, (.provenance.timing_ms.propose // .provenance.timing_ms.decide),
        ((.provenance.milp.solver_seconds // -0.001) * 1000)] | @tsv' "$BODY" >>"$WORK/timings"
    [[ "$(jq .provenance.time_limited "$BODY")" == true ]] && TIME_LIMITED=$((${TIME_LIMITED:-0} + 1))
  fi
  req POST "/v1/sessions/$SID/observations" \
    "$(jq -c '{setting: .setting, status: "aborted", suggestion_id: .id}' "$BODY")"
  expect_status 201
done
ticks_after="$(server_cpu_ticks)"
load_after="$(cut -d' ' -f1-3 /proc/loadavg)"
clk="$(getconf CLK_TCK)"

summary() {  # column of $WORK/timings -> {"p50","p90","p99","max","n"} (nearest rank), or null
  cut -f"$1" "$WORK/timings" | awk '$1 >= 0' | sort -g | awk '
    { x[NR] = $1 }
    function rank(q,  k) { k = int(q * NR); if (k < q * NR) k++; if (k < 1) k = 1; return x[k] }
    END { if (NR == 0) { print "null"; exit }
          printf "{\"p50\":%.2f,\"p90\":%.2f,\"p99\":%.2f,\"max\":%.2f,\"n\":%d}\n",
                 rank(0.5), rank(0.9), rank(0.99), x[NR], NR }'
}
jq -n --arg model_type "$MODEL_TYPE" --arg policy "$POLICY" --argjson asks "$ASKS" --argjson obs "$OBSERVATIONS" \
  --argjson no_safe "${NO_SAFE:-0}" --argjson time_limited "${TIME_LIMITED:-0}" \
  --argjson http "$(summary 1)" --argjson total "$(summary 2)" --argjson fit "$(summary 3)" \
  --argjson propose "$(summary 4)" --argjson milp "$(summary 5)" \
  --argjson cpu "$(awk -v a="$ticks_before" -v b="$ticks_after" -v c="$clk" -v n=$((ASKS + WARMUP)) \
      'BEGIN { printf "%.2f", (b - a) * 1000 / c / n }')" \
  --arg lb "$load_before" --arg la "$load_after" \
  '{model_type: $model_type, policy: $policy, observations: $obs, asks: $asks, http_ms: $http,
    server_compute_ms: $total, fit_ms: $fit, propose_ms: $propose, milp_solver_ms: $milp,
    no_safe_setting: $no_safe, time_limited: $time_limited,
    server_cpu_ms_per_ask_and_abort: $cpu, loadavg_before: $lb, loadavg_after: $la}'
