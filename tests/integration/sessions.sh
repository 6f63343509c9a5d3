#!/usr/bin/env bash
# Sessions over real HTTP: create (defaults and explicit), get, list with the subject filter and
# pagination, get-or-create by name (200 / 409), patch limits, archive, unknown session.
source "$(dirname "$0")/lib.sh" "$1"

start_server --quiet

# --- create with defaults ---------------------------------------------------------------------
req POST /v1/sessions '{"model_type":"admets","subject_id":"rat-1"}'
expect_status 201
S1="$(jbody .id)"
[[ "$S1" =~ ^ses_[0-9a-f]{24}$ ]] || fail "session id '$S1' has not the documented shape"
ok
expect_header Location "/v1/sessions/$S1"
expect_header Content-Type application/json
expect_json '.model_type' '"admets"'
expect_json '.subject_id' '"rat-1"'
expect_json '.name' 'null'
expect_json '.state' '"active"'
expect_json '.observation_count' '0'
expect_json '.space' '{"amplitude":{"max":4.0,"min":0.0,"step":0.05}}'
expect_json '.safety' '{"epsilon":0.05,"hard_max":4.0,"max_step":1.0,"threshold":0.0,"safe_settings":[0,0.5,1],"safe_below":null,"session_risk":null,"planned_steps":15}'
expect_json '.lambda' '1.0'
expect_json '.seed | type' '"number"'
expect_json '(.created_at | test("^[0-9]{4}-[0-9]{2}-[0-9]{2}T[0-9:.]+Z$"))' 'true'

# --- create with everything explicit ----------------------------------------------------------
req POST /v1/sessions '{"model_type":"admets","subject_id":"rat-2","space":{"amplitude":{"min":0.5,"max":3,"step":0.1}},"safety":{"threshold":-0.2,"epsilon":0.1,"hard_max":2.5,"max_step":0.5},"lambda":2.5,"seed":42}'
expect_status 201
S2="$(jbody .id)"
expect_json '.space' '{"amplitude":{"max":3.0,"min":0.5,"step":0.1}}'
expect_json '.safety' '{"epsilon":0.1,"hard_max":2.5,"max_step":0.5,"threshold":-0.2,"safe_settings":[0.5,1],"safe_below":null,"session_risk":null,"planned_steps":15}'
expect_json '.lambda' '2.5'
expect_json '.seed' '42'

# --- get ----------------------------------------------------------------------------------------
req GET "/v1/sessions/$S2"
expect_status 200
expect_json '.id' "\"$S2\""
expect_json '.seed' '42'
expect_json '.safety.hard_max' '2.5'

req GET "/v1/sessions/ses_000000000000000000000000"
expect_error 404 not_found
req GET "/v1/sessions/$S2?verbose=1"
expect_error 400 unknown_parameter verbose
# The write routes refuse unknown query parameters too (they were ignored), and write nothing.
N_BEFORE="$(sqlite3 "$DB" 'SELECT count(*) FROM sessions')"
req POST "/v1/sessions?dry_run=1" '{"model_type":"admets","subject_id":"rat-q"}'
expect_error 400 unknown_parameter dry_run
expect_eq "$(sqlite3 "$DB" 'SELECT count(*) FROM sessions')" "$N_BEFORE" "sessions after a refused create"
req PATCH "/v1/sessions/$S2?force=1" '{"safety":{"hard_max":2}}'
expect_error 400 unknown_parameter force
req POST "/v1/sessions/$S2/observations?x=1" '{"setting":{"amplitude":0.5},"outcome":{"ds":0.2},"status":"completed"}'
expect_error 400 unknown_parameter x

# --- list, subject filter, pagination -----------------------------------------------------------
for i in 1 2 3 4; do create_session rat-3 >/dev/null; done
req GET /v1/sessions
expect_status 200
expect_json '.items | length' '6'
expect_json '.next_page_token' 'null'
expect_json '[.items[].id][0:2]' "[\"$S1\",\"$S2\"]"

req GET '/v1/sessions?subject=rat-3'
expect_status 200
expect_json '.items | length' '4'
expect_json '[.items[].subject_id] | unique' '["rat-3"]'

req GET '/v1/sessions?subject=nobody'
expect_status 200
expect_json '.items' '[]'
expect_json '.next_page_token' 'null'

# Walk all sessions two at a time: every session exactly once, in creation order.
ALL="$(curl -sS -H "Authorization: Bearer $TOKEN" "$BASE/v1/sessions" | jq -c '[.items[].id]')"
seen="[]"
tok=""
pages=0
while :; do
  req GET "/v1/sessions?page_size=2${tok:+&page_token=$tok}"
  expect_status 200
  expect_json '(.items | length) <= 2' 'true'
  seen="$(jq -c --argjson s "$seen" '$s + [.items[].id]' "$BODY")"
  tok="$(jbody '.next_page_token // empty')"
  pages=$((pages + 1))
  [[ -z "$tok" ]] && break
  [[ $pages -lt 10 ]] || fail "pagination does not end"
done
expect_eq "$seen" "$ALL" "sessions seen through pagination"
expect_eq "$pages" 3 "pages of 2 for 6 sessions"

# Pagination with the subject filter.
req GET '/v1/sessions?subject=rat-3&page_size=3'
expect_status 200
expect_json '.items | length' '3'
tok="$(jbody .next_page_token)"
req GET "/v1/sessions?subject=rat-3&page_size=3&page_token=$tok"
expect_status 200
expect_json '.items | length' '1'
expect_json '.next_page_token' 'null'

req GET '/v1/sessions?page_size=0'
expect_error 400 invalid_argument page_size
req GET '/v1/sessions?page_size=201'
expect_error 400 invalid_argument page_size
req GET '/v1/sessions?page_size=abc'
expect_error 400 invalid_argument page_size
req GET '/v1/sessions?page_token=zz'
expect_error 400 invalid_page_token page_token
req GET '/v1/sessions?color=red'
expect_error 400 unknown_parameter color
req GET '/v1/sessions?subject=%zz'
expect_error 400 invalid_query

# --- get-or-create by name ------------------------------------------------------------------------
NAMED='{"model_type":"admets","subject_id":"rat-4","name":"rat-4-left","seed":7}'
req POST /v1/sessions "$NAMED"
expect_status 201
SN="$(jbody .id)"
expect_json '.name' '"rat-4-left"'
# Same body (members reordered, whitespace added): the same session, 200, nothing new.
req POST /v1/sessions '{ "seed": 7, "name": "rat-4-left", "subject_id": "rat-4", "model_type": "admets" }'
expect_status 200
expect_json '.id' "\"$SN\""
# Different body under the same name: 409.
req POST /v1/sessions '{"model_type":"admets","subject_id":"rat-4","name":"rat-4-left","seed":8}'
expect_error 409 name_conflict name
req GET '/v1/sessions?subject=rat-4'
expect_json '.items | length' '1'

# --- patch limits ---------------------------------------------------------------------------------
req PATCH "/v1/sessions/$S2" '{"safety":{"hard_max":2.0,"max_step":0.25}}'
expect_status 200
expect_json '.safety' '{"epsilon":0.1,"hard_max":2.0,"max_step":0.25,"threshold":-0.2,"safe_settings":[0.5,1],"safe_below":null,"session_risk":null,"planned_steps":15}'
req GET "/v1/sessions/$S2"
expect_json '.safety' '{"epsilon":0.1,"hard_max":2.0,"max_step":0.25,"threshold":-0.2,"safe_settings":[0.5,1],"safe_below":null,"session_risk":null,"planned_steps":15}'
req PATCH "/v1/sessions/$S2" '{"safety":{"epsilon":0.7}}'
expect_error 422 invalid_value safety.epsilon
req PATCH "/v1/sessions/$S2" '{"safety":{"hard_max":3.5}}'
expect_error 422 invalid_value safety.hard_max
req PATCH "/v1/sessions/$S2" '{"safety":{"max_step":0}}'
expect_error 422 invalid_value safety.max_step
req PATCH "/v1/sessions/$S2" '{"safety":{"threshold":"high"}}'
expect_error 400 "invalid_argument|invalid_type" safety.threshold
req PATCH "/v1/sessions/$S2" '{"safety":{"colour":1}}'
expect_error 400 "invalid_argument|unknown_field" safety.colour
req PATCH "/v1/sessions/$S2" '{"lambda":3}'
expect_error 400 unknown_field lambda
req PATCH "/v1/sessions/$S2" '{}'
expect_error 400 missing_field safety
req PATCH "/v1/sessions/$S2" '{"safety":[]}'
expect_error 400 invalid_type safety
req PATCH "/v1/sessions/ses_000000000000000000000000" '{"safety":{"hard_max":1}}'
expect_error 404 not_found
# Failed patches changed nothing.
req GET "/v1/sessions/$S2"
expect_json '.safety' '{"epsilon":0.1,"hard_max":2.0,"max_step":0.25,"threshold":-0.2,"safe_settings":[0.5,1],"safe_below":null,"session_risk":null,"planned_steps":15}'

# --- archive --------------------------------------------------------------------------------------
req POST "/v1/sessions/$S1/archive"
expect_status 200
expect_json '.state' '"archived"'
expect_json '.id' "\"$S1\""
req POST "/v1/sessions/$S1/archive"
expect_status 200
expect_json '.state' '"archived"'
req GET "/v1/sessions/$S1"
expect_json '.state' '"archived"'
req PATCH "/v1/sessions/$S1" '{"safety":{"hard_max":1}}'
expect_error 409 session_archived
req POST "/v1/sessions/$S1/observations" '{"setting":{"amplitude":1},"outcome":{"ds":0.1},"status":"completed"}'
expect_error 409 session_archived
req POST "/v1/sessions/ses_000000000000000000000000/archive"
expect_error 404 not_found
# Archived sessions are still listed.
req GET '/v1/sessions?subject=rat-1'
expect_json '[.items[] | {id, state}]' "[{\"id\":\"$S1\",\"state\":\"archived\"}]"

finish
