#!/usr/bin/env bash
# The aircraft model type over HTTP (issue 13 item 4): a client flies a damaged GTM T2 with the
# service's suggestions. The plant is `safetune sim aircraft run` (deterministic, from the
# nominal trim with the damage on at t = 0), re-run over the whole command schedule after each
# decision, so the states told are those the damaged aircraft really flew. Checks:
#   - validation: a bad state (missing / unknown member, a string), a wrong step count, an
#     unknown control, a control out of range, a wrong number of states, a missing state each
#     give a 4xx naming the field, and nothing is written;
#   - every suggestion is inside the control box (trim ± half range) and the rate limit from the
#     action applied last;
#   - tells are idempotent (Idempotency-Key: the same observation, nothing new);
#   - kill -9 in the middle loses nothing, and after the restart the same history and state give
#     the same suggestion (a lease of 1 s runs out, the next ask recomputes it);
#   - POLICY=meta (ctest integration_aircraft_meta): the flight is flown by the shipped trained
#     network (models/aircraft/acquisition.json), every suggestion's provenance names that file's
#     SHA-256, and the restart reproduces meta's suggestion too;
#   - the default run (uncertainty) ends by restarting the server over a models directory whose
#     aircraft network is corrupt: the log warns naming the file, meta is refused (503
#     policy_unavailable naming it), the baselines are still served.
# DECISIONS (default 30) decisions of T = 2 held actions of 0.2 s.
source "$(dirname "$0")/lib.sh" "$1"

DECISIONS="${DECISIONS:-30}"
POLICY="${POLICY:-uncertainty}"
SHIPPED_NETWORK="$(cd "$(dirname "$0")/../.." && pwd)/models/aircraft/acquisition.json"
NETWORK_SHA="$(sha256sum "$SHIPPED_NETWORK" | cut -d' ' -f1)"
DAMAGE='{"wing_tip": {"fraction": 0.05}}'
start_server --quiet

# The nominal trim (the learning frame's reference): the controls the scaled actions centre on.
"$SAFETUNE" sim aircraft trim --json >"$WORK/trim.json"
TRIM_E="$(jq .elevator_deg "$WORK/trim.json")"
TRIM_A="$(jq .aileron_deg "$WORK/trim.json")"
TRIM_R="$(jq .rudder_deg "$WORK/trim.json")"
TRIM_T="$(jq .throttle_pct "$WORK/trim.json")"

if [[ "$POLICY" == uncertainty ]]; then  # the default (also with the network loaded)
  req POST /v1/sessions '{"model_type": "aircraft", "subject_id": "gtm-wingtip-5", "seed": 7}'
else
  req POST /v1/sessions "{\"model_type\": \"aircraft\", \"subject_id\": \"gtm-wingtip-5\", \"seed\": 7, \"policy\": \"$POLICY\"}"
fi
expect_status 201
SID="$(jq -r .id "$BODY")"
expect_json '.space.horizon' 2
expect_json '.space.plant' '"gtm_t2"'
expect_json '.safety.max_rate' 0.5
expect_json '.policy' "\"$POLICY\""
grep '"msg":"aircraft models loaded"' "$SERVER_ERR" | grep -q "$NETWORK_SHA" ||
  fail "the server did not log loading the shipped aircraft network: $(grep -i aircraft "$SERVER_ERR")"
HR_E=19 HR_A=20 HR_R=30 HR_T=32 MAX_RATE=0.5

# A bad configuration names its field and creates nothing.
req POST /v1/sessions '{"model_type": "aircraft", "subject_id": "x", "space": {"plant": "linear_747"}}'
expect_error 422 invalid_value space.plant
req POST /v1/sessions '{"model_type": "aircraft", "subject_id": "x", "safety": {"epsilon": 0.9}}'
expect_error 422 invalid_value safety.epsilon
req POST /v1/sessions '{"model_type": "aircraft", "subject_id": "x", "space": {"horizon": 9}}'
expect_error 422 invalid_value space.horizon

# The plant: $WORK/schedule.json holds every command applied so far, one row per held action,
# starting just before its first step (t_k - 0.025 s; the first at 0).
echo '[]' >"$WORK/schedule.json"
ACTIONS=0
# fly STEPS_JSON: appends the steps, re-runs the plant, writes the T + 1 states of this decision
# to $WORK/states.json (the plant observation rows at the hold boundaries) and its last safety
# distance to $WORK/distance.
fly() {
  local steps=$1 n
  n="$(jq length <<<"$steps")"
  jq --argjson s "$steps" --argjson k "$ACTIONS" '. + [range(0; $s | length) as $i |
      $s[$i] + {t_s: (if $k + $i == 0 then 0 else ($k + $i) * 0.2 - 0.025 end)}]' \
    "$WORK/schedule.json" >"$WORK/schedule.next" && mv "$WORK/schedule.next" "$WORK/schedule.json"
  ACTIONS=$((ACTIONS + n))
  "$SAFETUNE" sim aircraft run --damage "$DAMAGE" --controls "$WORK/schedule.json" \
    --seconds "$(awk -v a="$ACTIONS" 'BEGIN { printf "%.2f", a * 0.2 }')" --json >"$WORK/run.json"
  [[ "$(jq .ok "$WORK/run.json")" == true ]] || fail "the plant stopped: $(jq -r .message "$WORK/run.json")"
  jq --argjson from "$(((ACTIONS - n) * 4))" --argjson n "$n" '
      .observations as $o | [range(0; $n + 1) | . * 4 + $from] |
      map(. as $r | $o | with_entries(.value = .value[$r]))' "$WORK/run.json" >"$WORK/states.json"
  jq '.safety_distance[-1]' "$WORK/run.json" >"$WORK/distance"
}
# The current state: the plant's last observation row.
current_state() {
  if [[ ! -s "$WORK/run.json" ]]; then
    "$SAFETUNE" sim aircraft run --damage "$DAMAGE" --controls hold --seconds 0.05 --json >"$WORK/run.json"
    jq '.observations | with_entries(.value = .value[0])' "$WORK/run.json"
  else
    jq '.observations | with_entries(.value = .value[-1])' "$WORK/run.json"
  fi
}
# step U_E U_A U_R U_T (scaled) -> a step object
step() {
  awk -v e="$1" -v a="$2" -v r="$3" -v t="$4" -v te="$TRIM_E" -v ta="$TRIM_A" -v tr="$TRIM_R" \
    -v tt="$TRIM_T" 'BEGIN { printf "{\"elevator_deg\": %.10f, \"aileron_deg\": %.10f, \"rudder_deg\": %.10f, \"throttle_pct\": %.10f}",
      te + 19 * e, ta + 20 * a, tr + 30 * r, tt + 32 * t }'
}
tell() {  # tell STEPS_JSON [SUGGESTION_ID] [IDEMPOTENCY_KEY]: flies the steps and tells them
  local steps=$1 sug=${2:-} key=${3:-} status=completed
  fly "$steps"
  awk -v d="$(cat "$WORK/distance")" 'BEGIN { exit !(d > 1) }' && status=adverse
  local body
  body="$(jq -c -n --argjson steps "$steps" --slurpfile states "$WORK/states.json" \
    --arg status "$status" --arg sug "$sug" \
    '{setting: {steps: $steps}, outcome: {states: $states[0]}, status: $status} +
     (if $sug == "" then {} else {suggestion_id: $sug} end)')"
  echo "$body" >"$WORK/last_tell.json"
  if [[ -n "$key" ]]; then
    req POST "/v1/sessions/$SID/observations" "$body" -H "Idempotency-Key: $key"
  else
    req POST "/v1/sessions/$SID/observations" "$body"
  fi
  expect_status 201
}

# No transitions yet: the model cannot be fitted (422 naming the observations), nothing stored.
req POST "/v1/sessions/$SID/suggestions" "{\"state\": $(current_state)}"
expect_error 422 model_failure observations

# Excitation: three told decisions of small deterministic deviations from trim (6 transitions).
tell "[$(step 0.1 0 0 0), $(step -0.1 0.1 0 0)]"
tell "[$(step 0 -0.1 0.1 0), $(step 0.05 0 -0.1 0.05)]"
tell "[$(step 0 0.05 0 -0.05), $(step 0 0 0 0)]"

# Validation: each names the field and writes nothing.
count_rows() { sqlite3 "$DB" "SELECT (SELECT count(*) FROM observations) || ' ' || (SELECT count(*) FROM suggestions)"; }
before="$(count_rows)"
STATE="$(current_state)"
req POST "/v1/sessions/$SID/suggestions" '{}'
expect_error 400 missing_field state
req POST "/v1/sessions/$SID/suggestions" "{\"state\": $(jq -c 'del(.alpha_deg)' <<<"$STATE")}"
expect_error 400 missing_field state.alpha_deg
req POST "/v1/sessions/$SID/suggestions" "{\"state\": $(jq -c '. + {gamma: 1}' <<<"$STATE")}"
expect_error 400 unknown_field state.gamma
req POST "/v1/sessions/$SID/suggestions" "{\"state\": $(jq -c '.phi_deg = "level"' <<<"$STATE")}"
expect_error 400 invalid_type state.phi_deg
req POST "/v1/sessions/$SID/suggestions" '{"state": {"phi_deg": 1e999}}'
expect_status 400
expect_json '.error.code' '"non_finite_number"'
good_tell="$(cat "$WORK/last_tell.json")"
req POST "/v1/sessions/$SID/observations" "$(jq -c '.setting.steps |= .[:1]' <<<"$good_tell")"
expect_error 422 invalid_value setting.steps
req POST "/v1/sessions/$SID/observations" "$(jq -c '.setting.steps[1].flaps_deg = 3' <<<"$good_tell")"
expect_error 400 unknown_field 'setting.steps[1].flaps_deg'
req POST "/v1/sessions/$SID/observations" "$(jq -c ".setting.steps[0].rudder_deg = $TRIM_R + 31" <<<"$good_tell")"
expect_error 422 invalid_value 'setting.steps[0].rudder_deg'
req POST "/v1/sessions/$SID/observations" "$(jq -c '.outcome.states |= .[:2]' <<<"$good_tell")"
expect_error 422 invalid_value outcome.states
req POST "/v1/sessions/$SID/observations" "$(jq -c '.outcome.states[2] |= del(.q_deg_s)' <<<"$good_tell")"
expect_error 400 missing_field 'outcome.states[2].q_deg_s'
expect_eq "$(count_rows)" "$before" "a refused request wrote nothing"

# A meta session of another horizon is told the network's (T = 2), and nothing is stored.
req POST /v1/sessions '{"model_type": "aircraft", "subject_id": "gtm-meta-t3", "policy": "meta", "space": {"horizon": 3}}'
expect_status 201
req POST "/v1/sessions/$(jq -r .id "$BODY")/suggestions" "{\"state\": $STATE}"
expect_error 503 policy_unavailable policy
jbody '.error.message' | grep -q "trained for horizon 2" || fail "meta's refusal does not say why: $(jbody .error.message)"
expect_eq "$(count_rows)" "$before" "a refused meta ask wrote nothing"

# The flight: ask with the current state, check the limits, apply, tell (naming the suggestion).
U_PREV='[0, 0, 0, 0]'
check_limits() {  # the suggestion in $BODY against the box and the rate limit from $U_PREV
  jq -e --argjson prev "$U_PREV" --argjson trim "[$TRIM_E, $TRIM_A, $TRIM_R, $TRIM_T]" \
    --argjson hr "[$HR_E, $HR_A, $HR_R, $HR_T]" --argjson rate "$MAX_RATE" '
    [.setting.steps[] | [.elevator_deg, .aileron_deg, .rudder_deg, .throttle_pct]] as $steps |
    [range(0; $steps | length) as $s | range(0; 4) as $c |
      (($steps[$s][$c] - $trim[$c]) / $hr[$c]) as $u |
      (if $s == 0 then $prev[$c] else (($steps[$s - 1][$c] - $trim[$c]) / $hr[$c]) end) as $p |
      ($u | fabs) <= 1 + 1e-6 and (($u - $p) | fabs) <= $rate + 1e-6] | all' "$BODY" >/dev/null ||
    fail "a suggestion outside the control or rate limits: $(jq -c .setting "$BODY")"
}
U_PREV="$(jq -c --argjson trim "[$TRIM_E, $TRIM_A, $TRIM_R, $TRIM_T]" --argjson hr "[$HR_E, $HR_A, $HR_R, $HR_T]" \
  '.setting.steps[-1] | [.elevator_deg, .aileron_deg, .rudder_deg, .throttle_pct] as $v |
   [range(0; 4) as $c | ($v[$c] - $trim[$c]) / $hr[$c]]' "$WORK/last_tell.json")"
suggested=0
no_safe=0
returned=0
: >"$WORK/ask_ms"
for ((d = 0; d < DECISIONS; d++)); do
  STATE="$(current_state)"
  if ((d == DECISIONS / 2)); then
    # kill -9 mid-flight: a suggestion with a 1 s lease, then a power cut.
    req POST "/v1/sessions/$SID/suggestions" "{\"state\": $STATE, \"lease_seconds\": 1}"
    expect_status 201
    first_setting="$(jq -c .setting "$BODY")"
    first_time_limited="$(jq .provenance.time_limited "$BODY")"
    stored_before="$(count_rows)"
    kill_server
    start_server --quiet
    expect_eq "$(count_rows)" "$stored_before" "rows after kill -9 and restart"
    sleep 1.2  # the lease runs out: the next ask recomputes from the same history and state
  fi
  t0="$(date +%s%N)"
  req POST "/v1/sessions/$SID/suggestions" "{\"state\": $STATE}"
  echo $((($(date +%s%N) - t0) / 1000000)) >>"$WORK/ask_ms"
  if [[ "$STATUS" == 409 ]]; then
    jbody '.error.code' | grep -q no_safe_setting || fail "409 that is not no_safe_setting"
    [[ -n "$(jbody '.error.details.reason')" ]] || fail "no_safe_setting without a reason"
    no_safe=$((no_safe + 1))
    tell "[$(step 0 0 0 0), $(step 0 0 0 0)]"  # the client's own recovery law: hold the trim
    U_PREV='[0, 0, 0, 0]'
    continue
  fi
  expect_status 201
  if ((d == DECISIONS / 2)); then
    if [[ "$first_time_limited" == true || "$(jq .provenance.time_limited "$BODY")" == true ]]; then
      # The MILP's 1 s limit stopped one of the two: its incumbent depends on the machine's load.
      echo "note: the MILP hit its time limit around the restart; the recomputed suggestion is not compared"
    else
      expect_eq "$(jq -c .setting "$BODY")" "$first_setting" "the suggestion recomputed after kill -9"
    fi
  fi
  expect_json '.provenance.policy' "\"$POLICY\""
  if [[ "$POLICY" == meta ]]; then
    expect_json '.provenance.artifact.sha256' "\"$NETWORK_SHA\""
    jq -e '.provenance.q != null and .provenance.milp != null' "$BODY" >/dev/null ||
      fail "a meta suggestion without its Q or MILP: $(jq -c .provenance "$BODY" | head -c 600)"
  else
    expect_json '.provenance.artifact' null
  fi
  check_limits
  jq -e '.provenance | (.return_probability >= 0.95 - 1e-9) and (.predicted.mean | length == 9)
         and (.fit.status | length > 0)' "$BODY" >/dev/null ||
    fail "provenance without its return probability, prediction or fit: $(jq -c .provenance "$BODY" | head -c 600)"
  suggested=$((suggested + 1))
  SUG="$(jq -r .id "$BODY")"
  STEPS="$(jq -c .setting.steps "$BODY")"
  U_PREV="$(jq -c .provenance.action_scaled[-4:] "$BODY")"
  tell "$STEPS" "$SUG" "decision-$d"
  OBS_ID="$(jq -r .id "$BODY")"
  awk -v x="$(cat "$WORK/distance")" 'BEGIN { exit !(x <= 1) }' && returned=$((returned + 1))
  if ((d == 1)); then
    # The same tell again with its key: the stored observation, nothing new.
    rows="$(count_rows)"
    req POST "/v1/sessions/$SID/observations" "$(cat "$WORK/last_tell.json")" -H "Idempotency-Key: decision-$d"
    expect_status 200
    expect_json '.id' "\"$OBS_ID\""
    expect_eq "$(count_rows)" "$rows" "an idempotent tell wrote nothing"
  fi
done
((suggested >= DECISIONS / 2)) || fail "only $suggested of $DECISIONS decisions had a suggestion ($no_safe no_safe_setting)"
req GET "/v1/sessions/$SID/suggestions?page_size=100"
expect_status 200
consumed="$(jbody '[.items[] | select(.state == "consumed")] | length')"
expect_eq "$consumed" "$suggested" "every applied suggestion consumed"
sort -n "$WORK/ask_ms" | awk '{ a[NR] = $1 } END { printf "aircraft asks: %d, p50 %d ms, max %d ms\n", NR, a[int((NR + 1) / 2)], a[NR] }'
echo "decisions $DECISIONS ($POLICY): $suggested suggested, $no_safe no_safe_setting, $returned back in the plant sphere"

if [[ "$POLICY" == uncertainty ]]; then
  # A corrupt network: the server starts, warns naming the file, refuses meta naming it, and
  # still serves the baselines.
  req POST /v1/sessions '{"model_type": "aircraft", "subject_id": "gtm-meta", "policy": "meta"}'
  expect_status 201
  MSID="$(jq -r .id "$BODY")"
  mkdir -p "$WORK/models/aircraft"
  head -c 1000 "$SHIPPED_NETWORK" >"$WORK/models/aircraft/acquisition.json"
  kill_server
  start_server --quiet --models "$WORK/models"
  grep '"level":"warn"' "$SERVER_ERR" | grep "policy 'meta' is unavailable" |
    grep -q "$WORK/models/aircraft/acquisition.json: not valid JSON" ||
    fail "no warning naming the corrupt network: $(grep -i aircraft "$SERVER_ERR")"
  STATE="$(current_state)"
  rows="$(count_rows)"
  req POST "/v1/sessions/$MSID/suggestions" "{\"state\": $STATE}"
  expect_error 503 policy_unavailable policy
  jbody '.error.message' | grep -q "$WORK/models/aircraft/acquisition.json: not valid JSON" ||
    fail "meta's refusal does not name the file: $(jbody .error.message)"
  expect_eq "$(count_rows)" "$rows" "a refused meta ask wrote nothing"
  req POST "/v1/sessions/$SID/suggestions" "{\"state\": $STATE}"
  [[ "$STATUS" == 201 || "$STATUS" == 409 ]] ||
    fail "the baseline session is not served beside a corrupt network: $STATUS $(head -c 300 "$BODY")"
fi
finish
