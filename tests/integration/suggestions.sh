#!/usr/bin/env bash
# Suggestions end to end over real HTTP: an ADMETS session on a simulated rat (the synthetic-rat
# curve of algorithm.md §5 with fixed parameters and seeded noise, computed here in awk), the safe
# seeds, then 15 rounds of ask -> apply to the rat -> tell, checking at every round that the
# suggestion respects the hard maximum, the maximum step from the last safe setting (tracked by
# this script, not read from the server) and the chance constraint (from the provenance). Then
# the posterior, the LP export, fail-closed 409s, the restart reproducibility of the next
# suggestion and a small batch replay.
source "$(dirname "$0")/lib.sh" "$1"
command -v sqlite3 >/dev/null || { echo "sqlite3 is required" >&2; exit 2; }

# The policy under test: the shipped meta-learned one unless overridden.
POLICY="${SAFETUNE_IT_POLICY:-meta}"
HARD_MAX=2.5
MAX_STEP=0.5
EPSILON=0.05
Z=1.6448536269514722  # Phi^-1(1 - 0.05)

# rat_ds AMPLITUDE NOISE_SEED: DS = d0 - (d0 - d_inf) * sigmoid((a - a_thr) / w) + N(0, 0.1^2),
# clipped to [-1, 1]; d0 = 0.6, d_inf = -0.4, a_thr = 2.2 V, w = 0.35 V.
rat_ds() { sigmoid_rat_ds "$1" "$2" 0.6 -0.4 2.2 0.35 0.1; }

tell() {  # tell AMPLITUDE DS [SUGGESTION_ID]
  local sid=${3:+,\"suggestion_id\":\"$3\"}
  req POST "/v1/sessions/$S/observations" "{\"setting\":{\"amplitude\":$1},\"outcome\":{\"ds\":$2},\"status\":\"completed\"$sid}"
  expect_status 201
}

start_server --quiet

# Fail closed before any observation: 409 and nothing stored. This script checks the certified
# path (every suggestion passes the chance constraint), so the session declares no safe settings
# (declared_safe.sh covers the default, the seeds declared safe).
S="$(create_session sim-rat "\"policy\":\"$POLICY\",\"seed\":5,\"safety\":{\"hard_max\":$HARD_MAX,\"max_step\":$MAX_STEP,\"epsilon\":$EPSILON,\"safe_settings\":[]}")"
expect_json '.policy' "\"$POLICY\""
req POST "/v1/sessions/$S/suggestions"
expect_error 409 no_safe_setting
expect_json '.error.details.reason' '"no_safe_anchor"'
req GET "/v1/sessions/$S/suggestions"
expect_json '.items | length' '0'

# The safe seeds.
LAST_SAFE=""
SEED_N=0
for a in 0 0.5 1; do
  SEED_N=$((SEED_N + 1))
  ds="$(rat_ds "$a" "$SEED_N")"
  tell "$a" "$ds"
  awk "BEGIN { exit !($ds >= 0) }" && LAST_SAFE="$a"
done
[[ -n "$LAST_SAFE" ]] || fail "no seed was safe on the simulated rat"

UNSAFE=0
for round in $(seq 1 15); do
  req POST "/v1/sessions/$S/suggestions"
  expect_status 201
  IFS=$'\t' read -r SID A P_LAST PROB MU SD PPOL < <(jq -r '[.id, .setting.amplitude,
      .provenance.last_safe_setting, .provenance.predicted.probability_safe,
      .provenance.predicted.ds_mean, .provenance.predicted.ds_std, .provenance.policy] | @tsv' "$BODY")
  expect_eq "$PPOL" "$POLICY" "provenance.policy"
  check_awk "$A >= 0 && $A <= $HARD_MAX + 1e-9" "round $round: $A V is above the hard maximum $HARD_MAX"
  check_awk "($A - $LAST_SAFE) <= $MAX_STEP + 1e-9 && ($LAST_SAFE - $A) <= $MAX_STEP + 1e-9" \
    "round $round: $A V is more than $MAX_STEP V from the last safe setting $LAST_SAFE V"
  check_awk "$P_LAST == $LAST_SAFE" "round $round: provenance anchor $P_LAST, expected $LAST_SAFE"
  check_awk "$PROB >= 1 - $EPSILON - 1e-9" "round $round: probability of safety $PROB < 1 - $EPSILON"
  check_awk "$MU - $Z * $SD >= -1e-9" "round $round: mean - z std = $MU - $Z * $SD < 0"
  if [[ "$POLICY" == meta ]]; then
    expect_json '.provenance.milp.solver_status | type' '"string"'
    expect_json '.provenance.artifact.sha256 | length' '64'
    expect_json '.milp_url' "\"/v1/sessions/$S/suggestions/$SID/milp\""
  fi
  if [[ $round == 1 ]]; then
    # A repeated ask returns the same pending suggestion.
    req POST "/v1/sessions/$S/suggestions"
    expect_status 200
    expect_json '.id' "\"$SID\""
  fi
  ds="$(rat_ds "$A" $((100 + round)))"
  awk "BEGIN { exit !($ds < 0) }" && UNSAFE=$((UNSAFE + 1))
  tell "$A" "$ds" "$SID"
  awk "BEGIN { exit !($ds >= 0) }" && LAST_SAFE="$A"
  if [[ $round == 1 ]]; then
    req GET "/v1/sessions/$S/suggestions/$SID"
    expect_status 200
    expect_json '.state' '"consumed"'
  fi
done
echo "15 rounds: $UNSAFE observed DS < 0 (noisy observations; the limit is on the model's probability)" >&2

req GET "/v1/sessions/$S/suggestions"
expect_json '.items | length' '15'
expect_json '[.items[].state] | unique' '["consumed"]'

# The posterior on the grid.
req GET "/v1/sessions/$S/posterior"
expect_status 200
expect_json '.grid | length' '81'
expect_json '.mean | length' '81'
expect_json '.observation_count' '18'
expect_json '.optimum | type' '"object"'
expect_json '[.safe_set[] | select(. > 2.5 + 1e-9)] | length' '0'
expect_json '(.optimum.amplitude as $o | [.safe_set[] | select(. == $o)] | length)' '1'
expect_json '[range(0; 81) as $g | select(.lower[$g] > .mean[$g] or .upper[$g] < .mean[$g])] | length' '0'

# The LP of the last suggestion.
req GET "/v1/sessions/$S/suggestions/$SID/milp"
if [[ "$POLICY" == meta ]]; then
  expect_status 200
  get_header Content-Type
  [[ "$HV" == text/plain* ]] || fail "LP Content-Type: $HV"
  ok
  grep -qi 'subject to' "$BODY" || fail "the LP text has no constraints section"
  ok
else
  expect_error 404 no_milp
fi

# Restart reproducibility: ask, restart the server on the same database, let the lease lapse,
# ask again: the same setting from the same seed.
req POST "/v1/sessions/$S/suggestions"
expect_status 201
BEFORE="$(jq -c '{setting, seed: .provenance.seed, predicted: .provenance.predicted, gp: .provenance.gp}' "$BODY")"
stop_server
expect_eq "$EXIT_CODE" 0 "graceful exit"
sqlite3 "$DB" "UPDATE suggestions SET lease_expires_at = '2000-01-01T00:00:00.000Z' WHERE state = 'pending'"
start_server --quiet
req POST "/v1/sessions/$S/suggestions"
expect_status 201
AFTER="$(jq -c '{setting, seed: .provenance.seed, predicted: .provenance.predicted, gp: .provenance.gp}' "$BODY")"
expect_eq "$AFTER" "$BEFORE" "the next suggestion after a restart"
expect_json '.seq' '17'

# New limits expire the pending suggestion and bind the next one.
req PATCH "/v1/sessions/$S" '{"safety":{"hard_max":0.5}}'
expect_status 200
req POST "/v1/sessions/$S/suggestions"
if [[ "$STATUS" == 201 ]]; then
  check_awk "$(jbody .setting.amplitude) <= 0.5 + 1e-9" "a suggestion above the new hard maximum"
else
  expect_error 409 no_safe_setting
fi

# A small batch replay (CSV body).
printf 'rat_id,amplitude_v,ds\nr1,0,0.31\nr1,0.5,0.42\nr1,1,0.52\nr1,1.5,0.4\nr1,2,0.18\nr1,2.5,-0.1\nr1,3,-0.35\n' >"$WORK/rat.csv"
req POST "/v1/replays?subject=r1&policy=bao&steps=3&trials=2&seed=0" "" \
  -H 'Content-Type: text/csv' --data-binary "@$WORK/rat.csv"
expect_status 200
expect_json '[.subject, .policy, .trials, .steps]' '["r1", "bao", 2, 3]'
expect_json '.trajectories | length' '2'
expect_json '.unsafe_rate | type' '"number"'
req POST "/v1/replays?subject=r1&policy=bao&steps=1000&trials=1000" "" \
  -H 'Content-Type: text/csv' --data-binary "@$WORK/rat.csv"
expect_error 422 replay_too_large trials

# A server without the trained models: sessions still work, meta answers 503 policy_unavailable
# (never another policy), and the baselines still run.
stop_server
DB="$WORK/nomodels.db"
start_server --quiet --models "$WORK/no-such-models"
log_has '"msg":"ADMETS models not loaded'
S="$(create_session no-models '"policy":"meta","seed":1')"
tell 0.5 0.4
req POST "/v1/sessions/$S/suggestions"
expect_error 503 policy_unavailable policy
req GET "/v1/sessions/$S/suggestions"
expect_json '.items | length' '0'
S="$(create_session no-models-bao '"policy":"bao","seed":1')"
tell 0 0.35
tell 0.5 0.5
tell 1 0.55
req POST "/v1/sessions/$S/suggestions"
expect_status 201

finish
