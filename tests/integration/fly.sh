#!/usr/bin/env bash
# The service's own clients against a real server (issue 13 item 5): `safetune sim aircraft fly`
# flies a damaged GTM T2 over HTTP (ask, apply, tell) and `safetune sim admets fly` stimulates a
# rat twin. Checks, on their JSON output and on the server's records:
#   - aircraft: the decisions asked for were flown (fewer only when the plant ended the flight,
#     whose last decision is then told as failed); every suggested step is inside the control box
#     (|u| <= 1 in half ranges) and the rate limit from the action before it; the return rate is
#     returned / flown, in [0, 1]; one learning-curve entry per decision; the server holds the
#     excitation and every decision as observations, and every suggestion flown is consumed;
#   - the CLI's failures: a refused port, a bad URL, a wrong token each exit non-zero naming why;
#   - admets (left out, with a note naming the path, when the shared rat data is absent; the
#     aircraft part still runs and counts): the
#     decisions, the amplitudes inside [0, hard_max], the unsafe rate in [0, 1], the curve.
# DECISIONS (default 4) aircraft decisions, ADMETS_DECISIONS (default 5).
source "$(dirname "$0")/lib.sh" "$1"

DECISIONS="${DECISIONS:-4}"
ADMETS_DECISIONS="${ADMETS_DECISIONS:-5}"
start_server --quiet
(umask 077 && printf '%s\n' "$TOKEN" >"$WORK/token")

# ---- the aircraft ----
J="$WORK/aircraft.json"
"$SAFETUNE" sim aircraft fly --server "$BASE" --token "@$WORK/token" \
  --damage '{"wing_tip": {"fraction": 0.05}}' --decisions "$DECISIONS" --seed 3 --json \
  >"$J" 2>"$WORK/aircraft.err" || fail "sim aircraft fly exited $?: $(cat "$WORK/aircraft.err")"
ok
expect_eq "$(jq -r .error "$J")" null "no error"
FLOWN="$(jq '.decisions | length' "$J")"
if [[ "$(jq -r .ended "$J")" == "" ]]; then
  expect_eq "$FLOWN" "$DECISIONS" "decisions flown"
else
  # The plant may end a flight (alpha at its hard limit, which the L1 sphere does not exclude):
  # then the last decision is told as failed (no outcome) and the run stops there, without error.
  echo "note: the flight ended after $FLOWN decisions: $(jq -c '[.ended, .decisions[-1].status]' "$J")"
  expect_eq "$(jq -r '.decisions[-1].status' "$J")" failed "an ended flight's last decision"
fi
expect_eq "$(jq '.learning_curve | length' "$J")" "$FLOWN" "one learning-curve entry per decision"
expect_eq "$(jq -r .model_type "$J")" aircraft "model type"
jq -e '.return_rate >= 0 and .return_rate <= 1 and
       .return_rate == (if .decisions_flown > 0 then .returned / .decisions_flown else 0 end)' "$J" >/dev/null ||
  fail "return rate: $(jq -c '{return_rate, returned, decisions_flown}' "$J")"
ok
jq -e '.max_rate as $rate | [.decisions[] | select(.kind == "suggested") |
         .u_prev as $prev | .actions as $a |
         range(0; $a | length) as $s | range(0; 4) as $c |
         (($a[$s][$c] | fabs) <= 1 + 1e-6) and
         ((($a[$s][$c] - (if $s == 0 then $prev[$c] else $a[$s - 1][$c] end)) | fabs) <= $rate + 1e-6)] |
       all' "$J" >/dev/null || fail "a suggested step outside the control or rate limits: $(jq -c '[.decisions[] | {u_prev, actions}]' "$J")"
ok
jq -e '[.decisions[] | select(.kind == "suggested" and .status != "failed") | (.return_probability >= 0.95 - 1e-9) and
         (.prediction_error_l1 | type == "number")] | all' "$J" >/dev/null ||
  fail "a suggested decision without its return probability or prediction error"
ok
suggested="$(jq .suggested "$J")"
(( suggested + $(jq .no_safe_setting "$J") == FLOWN )) || fail "suggested + no_safe_setting != decisions"
ok
SID="$(jq -r .session_id "$J")"
req GET "/v1/sessions/$SID/observations?page_size=100"
expect_status 200
expect_eq "$(jbody '.items | length')" "$(( $(jq '.excitation_actions / .horizon | ceil' "$J") + FLOWN ))" \
  "observations stored (excitation + decisions)"
req GET "/v1/sessions/$SID/suggestions?page_size=100"
expect_status 200
# A suggestion told as failed (the last one of an ended flight) stays pending (the service's
# `failed` semantics); every other one flown is consumed.
consumed="$(jq '[.decisions[] | select(.kind == "suggested" and .status != "failed")] | length' "$J")"
expect_eq "$(jbody '[.items[] | select(.state == "consumed")] | length')" "$consumed" "suggestions consumed"

# The table (no --json) for one decision.
"$SAFETUNE" sim aircraft fly --server "$BASE" --token "@$WORK/token" --decisions 1 >"$WORK/table.txt" 2>&1 ||
  fail "sim aircraft fly (table) exited $?: $(cat "$WORK/table.txt")"
grep -q "return rate (L1 sphere)" "$WORK/table.txt" || fail "no return rate in the table: $(cat "$WORK/table.txt")"
ok

# The CLI's failures say why, and never crash.
set +e
"$SAFETUNE" sim aircraft fly --server "http://127.0.0.1:1" --token x --decisions 1 >/dev/null 2>"$WORK/refused.err"
rc_refused=$?
"$SAFETUNE" sim aircraft fly --server "https://127.0.0.1:$PORT" --token x >/dev/null 2>"$WORK/url.err"
rc_url=$?
"$SAFETUNE" sim aircraft fly --server "$BASE" --token st_not_a_token --json >"$WORK/badtoken.json" 2>"$WORK/badtoken.err"
rc_token=$?
set -e
expect_eq "$rc_refused" 1 "exit code on a refused port"
grep -q "connect_failed" "$WORK/refused.err" || fail "refused port: $(cat "$WORK/refused.err")"
ok
expect_eq "$rc_url" 2 "exit code on an https URL"
grep -q "https is not supported" "$WORK/url.err" || fail "https URL: $(cat "$WORK/url.err")"
ok
expect_eq "$rc_token" 1 "exit code on a wrong token"
jq -e '.error | test("HTTP 401")' "$WORK/badtoken.json" >/dev/null || fail "wrong token: $(cat "$WORK/badtoken.json")"
ok

# ---- ADMETS ----
set +e
"$SAFETUNE" sim admets fly --server "$BASE" --token "@$WORK/token" --subject ARN052 \
  --dataset "$WORK/absent.csv" >/dev/null 2>"$WORK/absent.err"
rc_absent=$?
set -e
expect_eq "$rc_absent" 1 "exit code without the dataset"
grep -q "absent at $WORK/absent.csv" "$WORK/absent.err" || fail "absent dataset: $(cat "$WORK/absent.err")"
ok

SHARED_DATA="$(shared_data_path data/rats/amplitude_ds_6rats.csv)"
# Without the rat data the aircraft part above still counts (a fresh clone's run checks it); only
# the ADMETS flight is left out, said on stdout.
if [[ ! -f "$SHARED_DATA" ]]; then
  echo "note: ADMETS flight left out: shared data absent: $SHARED_DATA (set SAFETUNE_SHARED_DIR)"
  finish
fi
A="$WORK/admets.json"
"$SAFETUNE" sim admets fly --server "$BASE" --token "@$WORK/token" --subject ARN052 \
  --dataset "$SHARED_DATA" --decisions "$ADMETS_DECISIONS" --seed 1 --json >"$A" 2>"$WORK/admets.err" ||
  fail "sim admets fly exited $?: $(cat "$WORK/admets.err")"
ok
expect_eq "$(jq -r .error "$A")" null "no error"
n="$(jq '.decisions | length' "$A")"
if [[ "$(jq -r '.stopped' "$A")" == null ]]; then
  expect_eq "$n" "$ADMETS_DECISIONS" "ADMETS decisions"
fi
expect_eq "$(jq '.learning_curve | length' "$A")" "$n" "one info-gain entry per decision"
expect_eq "$(jq '.seeds | length' "$A")" 3 "the declared-safe seeds recorded first"
ASID="$(jq -r .session_id "$A")"
req GET "/v1/sessions/$ASID"
expect_status 200
HARD_MAX="$(jbody .safety.hard_max)"
jq -e --argjson hard "$HARD_MAX" '[.decisions[] | .amplitude >= 0 and .amplitude <= $hard + 1e-9] | all' "$A" \
  >/dev/null || fail "an amplitude outside [0, hard_max]: $(jq -c '[.decisions[].amplitude]' "$A")"
ok
jq -e '.unsafe_rate >= 0 and .unsafe_rate <= 1 and .initial_error >= 0 and .true_optimum > 0' "$A" >/dev/null ||
  fail "ADMETS summary: $(jq -c '{unsafe_rate, initial_error, true_optimum}' "$A")"
ok
req GET "/v1/sessions/$ASID/observations?page_size=100"
expect_status 200
expect_eq "$(jbody '.items | length')" "$((3 + n))" "ADMETS observations stored (seeds + decisions)"
finish
