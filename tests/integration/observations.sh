#!/usr/bin/env bash
# Observations over real HTTP: create for each status, list with pagination, Idempotency-Key
# repeat (200, same id, nothing new) and conflict (409), validation of setting/outcome/status.
source "$(dirname "$0")/lib.sh" "$1"

start_server --quiet

S="$(create_session rat-9 '"space":{"amplitude":{"min":0,"max":3,"step":0.1}}')"

# --- one of each status -------------------------------------------------------------------------
req POST "/v1/sessions/$S/observations" '{"setting":{"amplitude":0.5},"outcome":{"ds":0.25},"status":"completed"}'
expect_status 201
O1="$(jbody .id)"
[[ "$O1" =~ ^obs_[0-9a-f]{24}$ ]] || fail "observation id '$O1' has not the documented shape"
ok
expect_header Location "/v1/sessions/$S/observations"
expect_json '.session_id' "\"$S\""
expect_json '.seq' '1'
expect_json '.setting' '{"amplitude":0.5}'
expect_json '.outcome' '{"ds":0.25}'
expect_json '.status' '"completed"'
expect_json '.suggestion_id' 'null'
expect_json '.idempotency_key' 'null'
expect_json '.created_at | type' '"string"'

req POST "/v1/sessions/$S/observations" '{"setting":{"amplitude":2.9},"outcome":{"ds":-0.4},"status":"adverse"}'
expect_status 201
expect_json '.seq' '2'
expect_json '.status' '"adverse"'
req POST "/v1/sessions/$S/observations" '{"setting":{"amplitude":1.0},"status":"failed"}'
expect_status 201
expect_json '.seq' '3'
expect_json '.outcome' 'null'
req POST "/v1/sessions/$S/observations" '{"setting":{"amplitude":1.0},"outcome":null,"status":"aborted"}'
expect_status 201
expect_json '.seq' '4'
expect_json '.outcome' 'null'

req GET "/v1/sessions/$S"
expect_json '.observation_count' '4'

# --- idempotency ----------------------------------------------------------------------------------
OBS='{"setting":{"amplitude":1.5},"outcome":{"ds":0.5},"status":"completed"}'
req POST "/v1/sessions/$S/observations" "$OBS" -H 'Idempotency-Key: key-A'
expect_status 201
OA="$(jbody .id)"
expect_json '.idempotency_key' '"key-A"'
expect_json '.seq' '5'
# The same body again (reordered members): the stored observation, 200, nothing new.
req POST "/v1/sessions/$S/observations" '{"status":"completed","outcome":{"ds":0.5},"setting":{"amplitude":1.5}}' -H 'Idempotency-Key: key-A'
expect_status 200
expect_json '.id' "\"$OA\""
expect_json '.seq' '5'
# Same key, different body: 409, and nothing written.
req POST "/v1/sessions/$S/observations" '{"setting":{"amplitude":1.5},"outcome":{"ds":0.6},"status":"completed"}' -H 'Idempotency-Key: key-A'
expect_error 409 idempotency_conflict Idempotency-Key
req GET "/v1/sessions/$S"
expect_json '.observation_count' '5'
# Keys are per session: the same key in another session is a new observation.
S_OTHER="$(create_session rat-10)"
req POST "/v1/sessions/$S_OTHER/observations" "$OBS" -H 'Idempotency-Key: key-A'
expect_status 201
expect_json '.seq' '1'
# Without a key, the same body twice is two observations.
req POST "/v1/sessions/$S_OTHER/observations" "$OBS"
expect_status 201
req POST "/v1/sessions/$S_OTHER/observations" "$OBS"
expect_status 201
expect_json '.seq' '3'
# Invalid keys.
req POST "/v1/sessions/$S/observations" "$OBS" -H "Idempotency-Key: $(printf 'k%.0s' {1..129})"
expect_error 400 invalid_idempotency_key Idempotency-Key
req POST "/v1/sessions/$S/observations" "$OBS" -H 'Idempotency-Key: has space'
expect_error 400 invalid_idempotency_key Idempotency-Key

# --- validation (each failure writes nothing) ------------------------------------------------------
post_obs() { req POST "/v1/sessions/$S/observations" "$1"; }
post_obs '{"setting":{"amplitude":3.5},"outcome":{"ds":0.1},"status":"completed"}'
expect_error 422 invalid_value setting.amplitude
post_obs '{"setting":{"amplitude":-0.1},"outcome":{"ds":0.1},"status":"completed"}'
expect_error 422 invalid_value setting.amplitude
post_obs '{"setting":{"amplitude":1},"outcome":{"ds":1.5},"status":"completed"}'
expect_error 422 invalid_value outcome.ds
post_obs '{"setting":{"amplitude":1},"outcome":{"ds":0.1},"status":"done"}'
expect_error 422 invalid_value status
post_obs '{"setting":{"amplitude":1},"outcome":{"ds":0.1},"status":"failed"}'
expect_error 422 invalid_value outcome
post_obs '{"setting":{"amplitude":1},"status":"completed"}'
expect_error 400 missing_field outcome
post_obs '{"outcome":{"ds":0.1},"status":"completed"}'
expect_error 400 missing_field setting
post_obs '{"setting":{"amplitude":1},"outcome":{"ds":0.1}}'
expect_error 400 missing_field status
post_obs '{"setting":{"amplitude":1},"outcome":{"ds":0.1},"status":7}'
expect_error 400 invalid_type status
post_obs '{"setting":{"amplitude":"1"},"outcome":{"ds":0.1},"status":"completed"}'
expect_error 400 "invalid_argument|invalid_type" setting.amplitude
post_obs '{"setting":1.0,"outcome":{"ds":0.1},"status":"completed"}'
expect_error 400 "invalid_argument|invalid_type" setting
post_obs '{"setting":{},"outcome":{"ds":0.1},"status":"completed"}'
expect_error 400 "invalid_argument|missing_field" setting.amplitude
post_obs '{"setting":{"amplitude":1,"width":60},"outcome":{"ds":0.1},"status":"completed"}'
expect_error 400 "invalid_argument|unknown_field" setting.width
post_obs '{"setting":{"amplitude":1},"outcome":{"ds":0.1,"p":2},"status":"completed"}'
expect_error 400 "invalid_argument|unknown_field" outcome.p
post_obs '{"setting":{"amplitude":1},"outcome":{"ds":0.1},"status":"completed","note":"x"}'
expect_error 400 unknown_field note
post_obs '{"setting":{"amplitude":1},"outcome":{"ds":0.1},"status":"completed","suggestion_id":"sug_nope"}'
expect_error 422 invalid_value suggestion_id
post_obs '{"setting":{"amplitude":1},"outcome":{"ds":1e999},"status":"completed"}'
expect_error 400 non_finite_number
req POST "/v1/sessions/ses_000000000000000000000000/observations" "$OBS"
expect_error 404 not_found
req GET "/v1/sessions/$S"
expect_json '.observation_count' '5'

# --- list and pagination ---------------------------------------------------------------------------
for i in $(seq 1 7); do
  post_obs "{\"setting\":{\"amplitude\":0.$i},\"outcome\":{\"ds\":0.0$i},\"status\":\"completed\"}"
  expect_status 201
done
req GET "/v1/sessions/$S/observations"
expect_status 200
expect_json '.items | length' '12'
expect_json '[.items[].seq]' "$(seq 1 12 | jq -cs .)"
expect_json '.items[0].id' "\"$O1\""
expect_json '.next_page_token' 'null'

seqs="[]"
tok=""
pages=0
while :; do
  req GET "/v1/sessions/$S/observations?page_size=5${tok:+&page_token=$tok}"
  expect_status 200
  seqs="$(jq -c --argjson s "$seqs" '$s + [.items[].seq]' "$BODY")"
  tok="$(jbody '.next_page_token // empty')"
  pages=$((pages + 1))
  [[ -z "$tok" ]] && break
  [[ $pages -lt 10 ]] || fail "pagination does not end"
done
expect_eq "$seqs" "$(seq 1 12 | jq -cs .)" "observation seqs through pagination"
expect_eq "$pages" 3 "pages of 5 for 12 observations"

# A session page token is not an observation page token.
req GET '/v1/sessions?page_size=1'
STOK="$(jbody .next_page_token)"
req GET "/v1/sessions/$S/observations?page_token=$STOK"
expect_error 400 invalid_page_token page_token
req GET "/v1/sessions/$S/observations?subject=x"
expect_error 400 unknown_parameter subject
req GET "/v1/sessions/ses_000000000000000000000000/observations"
expect_error 404 not_found

# --- archived sessions keep their observations and replay idempotent requests --------------------
req POST "/v1/sessions/$S/archive"
expect_status 200
req POST "/v1/sessions/$S/observations" "$OBS" -H 'Idempotency-Key: key-A'
expect_status 200
expect_json '.id' "\"$OA\""
req POST "/v1/sessions/$S/observations" "$OBS" -H 'Idempotency-Key: key-new'
expect_error 409 session_archived
req GET "/v1/sessions/$S/observations"
expect_json '.items | length' '12'

finish
