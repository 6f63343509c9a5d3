#!/usr/bin/env bash
# Authentication over real HTTP: the first token `serve` writes to <db>.admin-token, missing /
# malformed / wrong tokens (401), a second principal from `safetune token create` that cannot see
# the first one's sessions (404, and not in its lists), and --auth none. Scopes, expiry,
# revocation and the limits are in tokens.sh.
source "$(dirname "$0")/lib.sh" "$1"

start_server --quiet
[[ "$TOKEN" =~ ^st_[0-9a-f]{16}_[0-9a-f]{64}$ ]] || fail "no first token in the token file: $(cat "$SERVER_ERR")"
ok
expect_eq "$FIRST_TOKEN_FILE" "$DB.admin-token" "the first token's file"
grep -Eq 'st_[0-9a-f]{16}_' "$SERVER_OUT" "$SERVER_ERR" && fail "the first token was printed or logged"
ok
ADMIN="$TOKEN"
S="$(create_session rat-1)"
req POST "/v1/sessions/$S/observations" '{"setting":{"amplitude":1},"outcome":{"ds":0.2},"status":"completed"}'
expect_status 201

# --- 401 ------------------------------------------------------------------------------------------
AUTH_TOKEN=""
for path in /v1/sessions "/v1/sessions/$S" "/v1/sessions/$S/observations" /v1/model-types; do
  req GET "$path"
  expect_error 401 unauthenticated
  expect_header WWW-Authenticate Bearer
done
req POST /v1/sessions '{"model_type":"admets","subject_id":"r"}'
expect_error 401 unauthenticated
req GET /v1/sessions '' -H 'Authorization: Basic YWRtaW46YWRtaW4='
expect_error 401 unauthenticated
req GET /v1/sessions '' -H 'Authorization: Bearer'
expect_error 401 unauthenticated
req GET /v1/sessions '' -H 'Authorization: Bearer not-a-token'
expect_error 401 unauthenticated
# Right shape, right id, wrong secret.
WRONG="${ADMIN:0:20}$(printf '0%.0s' {1..64})"
[[ "$WRONG" != "$ADMIN" ]] || WRONG="${ADMIN:0:20}$(printf '1%.0s' {1..64})"
req GET /v1/sessions '' -H "Authorization: Bearer $WRONG"
expect_error 401 unauthenticated
# Unknown token id.
req GET /v1/sessions '' -H "Authorization: Bearer st_0000000000000000_$(printf 'a%.0s' {1..64})"
expect_error 401 unauthenticated
# Nothing was created by the refused POST.
AUTH_TOKEN="$ADMIN"
req GET /v1/sessions
expect_json '.items | length' '1'
# The scheme is case-insensitive.
AUTH_TOKEN=""
req GET /v1/sessions '' -H "Authorization: bearer $ADMIN"
expect_status 200
# Two Authorization headers are ambiguous (which one counts?): 400, whichever is valid.
req GET /v1/sessions '' -H "Authorization: Bearer $ADMIN" -H "Authorization: Bearer $WRONG"
expect_error 400 duplicate_header Authorization
AUTH_TOKEN="$ADMIN"
# Operations routes need no token.
AUTH_TOKEN=""
req GET /healthz
expect_status 200
req GET /readyz
expect_status 200
req GET /metrics
expect_status 200

# --- a second principal ---------------------------------------------------------------------------
OTHER="$("$SAFETUNE" token create --db "$DB" --name clinic-b)"
[[ "$OTHER" =~ ^st_[0-9a-f]{16}_[0-9a-f]{64}$ ]] || fail "token create printed '$OTHER'"
ok
[[ "$OTHER" != "$ADMIN" ]] || fail "token create returned the first token again"
ok
AUTH_TOKEN="$OTHER"
req GET "/v1/sessions/$S"
expect_error 404 not_found
req GET "/v1/sessions/$S/observations"
expect_error 404 not_found
req POST "/v1/sessions/$S/observations" '{"setting":{"amplitude":1},"outcome":{"ds":0.2},"status":"completed"}'
expect_error 404 not_found
req PATCH "/v1/sessions/$S" '{"safety":{"hard_max":1}}'
expect_error 404 not_found
req POST "/v1/sessions/$S/archive"
expect_error 404 not_found
req GET /v1/sessions
expect_status 200
expect_json '.items' '[]'
# Its own sessions work, and the same name can be used by both principals.
req POST /v1/sessions '{"model_type":"admets","subject_id":"rat-1","name":"shared-name"}'
expect_status 201
SB="$(jbody .id)"
AUTH_TOKEN="$ADMIN"
req POST /v1/sessions '{"model_type":"admets","subject_id":"rat-1","name":"shared-name"}'
expect_status 201
[[ "$(jbody .id)" != "$SB" ]] || fail "get-or-create by name crossed principals"
ok
req GET "/v1/sessions/$SB"
expect_error 404 not_found
req GET '/v1/sessions?subject=rat-1'
expect_json '.items | length' '2'
# The admin's session is untouched by the other principal's attempts.
req GET "/v1/sessions/$S"
expect_json '.state' '"active"'
expect_json '.observation_count' '1'

# A second token for an existing principal sees the same sessions.
OTHER2="$("$SAFETUNE" token create --db "$DB" --name clinic-b)"
AUTH_TOKEN="$OTHER2"
req GET "/v1/sessions/$SB"
expect_status 200

# token create refuses a missing name.
set +e
"$SAFETUNE" token create --db "$DB" >/dev/null 2>"$WORK/tc.err"
rc=$?
set -e
[[ $rc -ne 0 ]] || fail "token create without --name succeeded"
ok

# A restart keeps the tokens and prints no new first token.
stop_server
expect_eq "$EXIT_CODE" 0 "exit code after SIGTERM"
FIRST_SUM="$(sha256sum "$DB.admin-token")"
start_server --quiet
[[ -z "$FIRST_TOKEN_FILE" ]] || fail "a second first token was issued on restart"
ok
expect_eq "$(sha256sum "$DB.admin-token")" "$FIRST_SUM" "the first token's file after a restart"
AUTH_TOKEN="$ADMIN"
req GET "/v1/sessions/$S"
expect_status 200
stop_server

# --- --auth none ----------------------------------------------------------------------------------
DB="$WORK/dev.db"
start_server --auth none
grep -q '^st_' "$SERVER_OUT" && fail "--auth none printed a token"
ok
[[ ! -e "$DB.admin-token" ]] || fail "--auth none wrote a token file"
ok
log_has 'AUTHENTICATION IS DISABLED'
AUTH_TOKEN=""
req POST /v1/sessions '{"model_type":"admets","subject_id":"dev"}'
expect_status 201
req GET /v1/sessions
expect_json '.items | length' '1'

finish
