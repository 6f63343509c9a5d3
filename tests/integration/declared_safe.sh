#!/usr/bin/env bash
# Declared-safe settings (issue 11) end to end over real HTTP. A clinician's typical rat: the
# seeds 0, 0.5 and 1 V read DS 0.20, 0.25 and 0.20 — on main this was a 409 no_safe_setting on
# the first ask (with sigma_n = 0.33 the GP needs about seven repeats of a point before
# mu - 1.645 sigma >= 0). With the default declared-safe settings (the seeds) the session now
# gets a suggestion every round: 15 rounds of ask -> apply to a simulated rat -> tell, each
# suggestion inside the hard maximum and the maximum step (from the last safe setting; a declared
# setting also from the last applied one; tracked by this script), and labelled declared_safe (one of the declared settings) or certified (with its
# chance constraint checked from the provenance). Then the remaining 409: limits that exclude
# every declared-safe setting, with that reason in the message; PATCH of the declaration; and the
# per-session risk budget, whose spending is added up here round by round.
source "$(dirname "$0")/lib.sh" "$1"

POLICY="${SAFETUNE_IT_POLICY:-meta}"
HARD_MAX=3
MAX_STEP=1
EPSILON=0.05
Z=1.6448536269514722  # Phi^-1(1 - 0.05)

# rat_ds AMPLITUDE NOISE_SEED: a rat whose DS is about 0.2 at the seeds and falls below 0 near
# 2.2 V: DS = 0.22 - 0.62 * sigmoid((a - 2.2) / 0.4) + N(0, 0.33^2), clipped to [-1, 1].
rat_ds() { sigmoid_rat_ds "$1" "$2" 0.22 -0.40 2.2 0.4 0.33; }

tell() {  # tell AMPLITUDE DS [SUGGESTION_ID]
  local sid=${3:+,\"suggestion_id\":\"$3\"}
  req POST "/v1/sessions/$S/observations" "{\"setting\":{\"amplitude\":$1},\"outcome\":{\"ds\":$2},\"status\":\"completed\"$sid}"
  expect_status 201
  # The step reference: the last safe setting, else the last applied one.
  if awk "BEGIN { exit !($2 >= 0) }"; then LAST_SAFE="$1"; fi
  LAST_APPLIED="$1"
}

reference() {
  if [[ -n "$LAST_SAFE" ]]; then echo "$LAST_SAFE"; elif [[ -n "$LAST_APPLIED" ]]; then echo "$LAST_APPLIED"; else echo 0; fi
}

start_server --quiet

# The defaults: the seeds are declared safe, and a fresh session already gets one of them.
S="$(create_session typical-rat "\"policy\":\"$POLICY\",\"seed\":3,\"safety\":{\"hard_max\":$HARD_MAX,\"max_step\":$MAX_STEP,\"epsilon\":$EPSILON}")"
expect_json '.safety.safe_settings' '[0, 0.5, 1]'
expect_json '.safety.safe_below' 'null'
LAST_SAFE=""
LAST_APPLIED=""
req POST "/v1/sessions/$S/suggestions"
expect_status 201
expect_json '.provenance.safety_basis' '"declared_safe"'
expect_json '[.setting.amplitude] | inside([0, 0.5, 1])' 'true'
expect_json '.provenance.safety.safe_settings' '[0, 0.5, 1]'

# The seeds as in the issue: DS 0.20, 0.25, 0.20 (the pending suggestion expires).
tell 0 0.20
tell 0.5 0.25
tell 1 0.20

DECLARED=0
CERTIFIED=0
for round in $(seq 1 15); do
  req POST "/v1/sessions/$S/suggestions"
  [[ "$STATUS" == 201 ]] || fail "round $round: HTTP $STATUS (no dead end expected): $(head -c 400 "$BODY")"
  ok
  IFS=$'\t' read -r SID A BASIS CERT PROB MU SD < <(jq -r '[.id, .setting.amplitude,
      .provenance.safety_basis, .provenance.certified, .provenance.predicted.probability_safe,
      .provenance.predicted.ds_mean, .provenance.predicted.ds_std] | @tsv' "$BODY")
  REF="$(reference)"
  check_awk "$A >= 0 && $A <= $HARD_MAX + 1e-9" "round $round: $A V is outside [0, $HARD_MAX]"
  case "$BASIS" in
    declared_safe)
      DECLARED=$((DECLARED + 1))
      check_awk "$A == 0 || $A == 0.5 || $A == 1" "round $round: declared_safe at $A V, not a declared setting"
      # A declared setting steps from the anchor or from where the subject is now.
      check_awk "(($A - $REF) <= $MAX_STEP + 1e-9 && ($REF - $A) <= $MAX_STEP + 1e-9) || (($A - $LAST_APPLIED) <= $MAX_STEP + 1e-9 && ($LAST_APPLIED - $A) <= $MAX_STEP + 1e-9)" \
        "round $round: $A V is more than $MAX_STEP V from both $REF V and $LAST_APPLIED V"
      ;;
    certified)
      CERTIFIED=$((CERTIFIED + 1))
      check_awk "($A - $REF) <= $MAX_STEP + 1e-9 && ($REF - $A) <= $MAX_STEP + 1e-9" \
        "round $round: $A V is more than $MAX_STEP V from the last safe setting $REF V"
      expect_eq "$CERT" true "round $round: provenance.certified"
      check_awk "$PROB >= 1 - $EPSILON - 1e-9" "round $round: certified with probability $PROB < 1 - $EPSILON"
      check_awk "$MU - $Z * $SD >= -1e-9" "round $round: certified but mean - z std = $MU - $Z * $SD < 0"
      ;;
    *) fail "round $round: safety_basis '$BASIS'" ;;
  esac
  tell "$A" "$(rat_ds "$A" $((200 + round)))" "$SID"
done
echo "15 rounds without a 409: $DECLARED declared_safe, $CERTIFIED certified" >&2
expect_eq "$((DECLARED + CERTIFIED))" 15 "labelled suggestions"

# The posterior lists the declared grid points, and they are in its safe set.
req GET "/v1/sessions/$S/posterior"
expect_status 200
expect_json '.declared_safe' '[0, 0.5, 1]'
expect_json '[.declared_safe[] as $d | .safe_set | index($d)] | map(. != null) | all' 'true'

# The per-session risk budget: delta = 0.25 over 5 planned suggestions (epsilon_t = 0.05 while
# everything is certified) on a rat whose DS is higher (about 0.45 at the seeds, so the GP
# certifies amplitudes above them). Every round reports what it spent (epsilon_t if certified,
# 0 if declared safe) and what is left; the running sum is checked here, and once the budget is
# spent only declared-safe settings are suggested.
rat_hi() { sigmoid_rat_ds "$1" "$2" 0.45 -0.40 2.6 0.4 0.15; }
# (max_step 3: once the budget is spent the seeds must stay reachable from wherever bao went.)
S="$(create_session budget "\"policy\":\"bao\",\"seed\":6,\"safety\":{\"hard_max\":$HARD_MAX,\"max_step\":3,\"session_risk\":0.25,\"planned_steps\":5}")"
expect_json '.safety.session_risk' '0.25'
expect_json '.safety.planned_steps' '5'
LAST_SAFE=""
LAST_APPLIED=""
K=0
for a in 0 0.5 1 0 0.5 1; do K=$((K + 1)); tell "$a" "$(rat_hi "$a" $((300 + K)))"; done
SPENT=0
CERTIFIED=0
for round in $(seq 1 10); do
  req POST "/v1/sessions/$S/suggestions"
  [[ "$STATUS" == 201 ]] || fail "budget round $round: HTTP $STATUS: $(head -c 400 "$BODY")"
  ok
  IFS=$'\t' read -r SID A BASIS PROB EPS_T SB SPENDS SA LEFT EXH < <(jq -r '[.id, .setting.amplitude,
      .provenance.safety_basis, .provenance.predicted.probability_safe, .provenance.risk.epsilon_t,
      .provenance.risk.spent_before, .provenance.risk.spends, .provenance.risk.spent_after,
      .provenance.risk.left_after, .provenance.risk.exhausted] | @tsv' "$BODY")
  check_awk "$SB == $SPENT" "budget round $round: spent_before $SB, expected $SPENT"
  if [[ "$BASIS" == certified ]]; then
    CERTIFIED=$((CERTIFIED + 1))
    check_awk "$SPENDS == $EPS_T && $EPS_T > 0" "budget round $round: certified spends $SPENDS, epsilon_t $EPS_T"
    check_awk "$PROB >= 1 - $EPS_T - 1e-9" "budget round $round: probability $PROB < 1 - $EPS_T"
  else
    expect_eq "$BASIS" declared_safe "budget round $round: basis"
    check_awk "$SPENDS == 0" "budget round $round: a declared-safe suggestion spent $SPENDS"
  fi
  SPENT="$(awk "BEGIN { printf \"%.17g\", $SPENT + $SPENDS }")"
  check_awk "$SA == $SPENT && ($LEFT - (0.25 - $SPENT)) < 1e-12 && ((0.25 - $SPENT) - $LEFT) < 1e-12" \
    "budget round $round: spent_after $SA / left_after $LEFT, expected $SPENT / 0.25 - $SPENT"
  check_awk "$SPENT <= 0.25 + 1e-12" "budget round $round: spent $SPENT exceeds the budget 0.25"
  if [[ "$EXH" == true ]]; then expect_eq "$BASIS" declared_safe "budget round $round: exhausted"; fi
  tell "$A" "$(rat_hi "$A" $((400 + round)))" "$SID"
done
echo "risk budget: $CERTIFIED certified suggestions spent $SPENT of 0.25" >&2
check_awk "$CERTIFIED >= 1" "no certified suggestion: the budget was never spent"

# The only 409 left: limits that exclude every declared-safe setting, with that reason.
S="$(create_session excluded "\"policy\":\"$POLICY\",\"seed\":4,\"safety\":{\"hard_max\":0.5,\"safe_settings\":[1]}")"
LAST_SAFE=""
LAST_APPLIED=""
req POST "/v1/sessions/$S/suggestions"
expect_error 409 no_safe_setting
expect_json '.error.details.reason' '"no_safe_anchor"'
expect_json '.error.message | test("the hard limits exclude every declared-safe setting \\(1\\)")' 'true'
# Declaring a setting inside the limits (PATCH) ends the dead end.
req PATCH "/v1/sessions/$S" '{"safety":{"safe_settings":[0, 0.5, 1]}}'
expect_status 200
expect_json '.safety.safe_settings' '[0, 0.5, 1]'
req POST "/v1/sessions/$S/suggestions"
expect_status 201
expect_json '.provenance.safety_basis' '"declared_safe"'
check_awk "$(jbody .setting.amplitude) <= 0.5 + 1e-9" "a declared setting above the hard maximum"
# Invalid declarations are 422 with the field path, and change nothing.
req PATCH "/v1/sessions/$S" '{"safety":{"safe_settings":[0, 0.53]}}'
expect_error 422 invalid_value 'safety.safe_settings[1]'
req PATCH "/v1/sessions/$S" '{"safety":{"safe_below":"x"}}'
expect_error 400 invalid_type safety.safe_below
req GET "/v1/sessions/$S"
expect_json '.safety.safe_settings' '[0, 0.5, 1]'

# The confidence rule as a session field: absent means the shipped rule (and no member), a set
# one is stored normalized, decides (provenance.confidence reports it and z), is PATCHable with
# field-named errors, and every change is audited with the spec before and after.
expect_json '.safety | has("confidence")' 'false'
S="$(create_session student "\"policy\":\"bao\",\"seed\":5,\"safety\":{\"confidence\":{\"rule\":\"student_t\"}}")"
expect_json '.safety.confidence' '{"rule":"student_t","scale":null,"monotone":false}'
LAST_SAFE=""
LAST_APPLIED=""
tell 0 0.20
tell 0.5 0.25
tell 1 0.20
req POST "/v1/sessions/$S/suggestions"
expect_status 201
expect_json '.provenance.confidence.rule' '"student_t"'
expect_json '.provenance.safety.confidence.rule' '"student_t"'
check_awk "$(jbody .provenance.confidence.z) > 2.3533 && $(jbody .provenance.confidence.z) < 2.3534" "z is t_3(0.95) = 2.35336 after three observations"
req PATCH "/v1/sessions/$S" '{"safety":{"confidence":{"rule":"growing_beta","scale":0.5}}}'
expect_status 200
expect_json '.safety.confidence' '{"rule":"growing_beta","scale":0.5,"monotone":false}'
req PATCH "/v1/sessions/$S" '{"safety":{"confidence":{"rule":"t"}}}'
expect_error 422 invalid_value safety.confidence.rule
req PATCH "/v1/sessions/$S" '{"safety":{"confidence":{"rule":"gaussian","scale":1}}}'
expect_error 422 invalid_value safety.confidence.scale
req PATCH "/v1/sessions/$S" '{"safety":{"confidence":{"monotone":"yes"}}}'
expect_error 400 invalid_type safety.confidence.monotone
req POST "/v1/sessions/$S/suggestions"
expect_status 201
expect_json '.provenance.confidence' '{"rule":"growing_beta","scale":0.5,"monotone":false,"z":'"$(jbody .provenance.confidence.z)"'}'
req PATCH "/v1/sessions/$S" '{"safety":{"confidence":null}}'
expect_status 200
expect_json '.safety | has("confidence")' 'false'
req POST "/v1/sessions/$S/suggestions"
expect_status 201
expect_json '.provenance.confidence.rule' '"growing_beta"'
expect_json '.provenance.confidence.scale' '0.35'
AUDIT="$(sqlite3 "$DB" "SELECT detail FROM audit_log WHERE action = 'session.patch' AND resource = '$S' ORDER BY id")"
expect_eq "$(jq -sc '[.[] | [.before.confidence.rule, .after.confidence.rule]]' <<<"$AUDIT")" \
  '[["student_t","growing_beta"],["growing_beta",null]]' "audited confidence changes"

finish
