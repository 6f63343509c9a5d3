#!/usr/bin/env bash
# The token lifecycle over the CLI and real HTTP: `safetune token` usage, the first admin token in
# a 0600 file (never on stdout or in the log), create / list / revoke with scopes and expiry,
# 403 insufficient_scope, last-used times and read audits, 429 for a principal over its rate and
# for an address with too many failed authentications.
source "$(dirname "$0")/lib.sh" "$1"
command -v sqlite3 >/dev/null || { echo "sqlite3 (CLI) is required" >&2; exit 2; }
# The server writes last-used times and read audits in the background: wait for its lock.
sql() { sqlite3 -cmd '.timeout 5000' "$@"; }

# run_cli RC CMD...: runs the CLI, expects exit code RC; stdout in $WORK/cli.out, stderr in cli.err.
run_cli() {
  local want=$1 rc
  shift
  set +e
  "$SAFETUNE" "$@" >"$WORK/cli.out" 2>"$WORK/cli.err"
  rc=$?
  set -e
  [[ $rc -eq $want ]] || fail "safetune $*: exit $rc, expected $want: $(cat "$WORK/cli.err")"
  ok
}

# --- usage ----------------------------------------------------------------------------------------
run_cli 0 token --help
for sub in create list revoke; do
  grep -q "^  $sub" "$WORK/cli.out" || fail "token --help does not list '$sub'"
  ok
done
for sub in create list revoke; do
  run_cli 0 token "$sub" --help
  grep -q "usage: safetune token $sub" "$WORK/cli.out" || fail "token $sub --help"
  ok
done
run_cli 2 token
grep -q 'usage: safetune token' "$WORK/cli.err" || fail "bare 'token' prints no usage"
ok
run_cli 2 token frobnicate
grep -q "unknown command 'frobnicate'" "$WORK/cli.err" || fail "unknown token command"
ok
run_cli 0 --help
grep -q 'token list' "$WORK/cli.out" || fail "safetune --help does not list token list"
ok

# --- the first token: a 0600 file, never stdout or the log ---------------------------------------
start_server
expect_eq "$FIRST_TOKEN_FILE" "$DB.admin-token" "first token file"
expect_eq "$(stat -c %a "$FIRST_TOKEN_FILE")" 600 "first token file mode"
[[ "$TOKEN" =~ ^st_[0-9a-f]{16}_[0-9a-f]{64}$ ]] || fail "first token file holds '$TOKEN'"
ok
ADMIN="$TOKEN"
[[ ! -s "$SERVER_OUT" ]] || fail "serve wrote to stdout: $(cat "$SERVER_OUT")"
ok
grep -q "${ADMIN:20}" "$SERVER_ERR" && fail "the first token's secret is in the log"
ok
log_has '"msg":"first access token written".*"path":"'"$DB"'.admin-token"'

# --- create -----------------------------------------------------------------------------------------
run_cli 0 token create --db "$DB" --name viewer --scope read --expires 12h --label dashboard
READER="$(cat "$WORK/cli.out")"
[[ "$READER" =~ ^st_[0-9a-f]{16}_[0-9a-f]{64}$ ]] || fail "token create printed '$READER'"
ok
run_cli 0 token create --db "$DB" --name dr-a
CLINICIAN="$(cat "$WORK/cli.out")"
run_cli 0 token create --db "$DB" --name ops --scope admin --expires never
OPS="$(cat "$WORK/cli.out")"
run_cli 0 token create --db "$DB" --name dr-a --expires 30d
SHORT="$(cat "$WORK/cli.out")"
run_cli 2 token create --db "$DB" --name x --scope root
run_cli 2 token create --db "$DB" --name x --expires 5m
run_cli 2 token create --db "$DB" --name x --expires 0d
run_cli 2 token create --db "$DB" --scope read

# --- list: every token, never a secret ----------------------------------------------------------
run_cli 0 token list --db "$DB"
for t in "$ADMIN" "$READER" "$CLINICIAN" "$OPS"; do
  grep -q "${t:3:16}" "$WORK/cli.out" || fail "token list lacks ${t:3:16}"
  ok
  grep -q "${t:20}" "$WORK/cli.out" && fail "token list shows a secret"
  ok
done
run_cli 0 token list --db "$DB" --json
L="$WORK/list.json"
cp "$WORK/cli.out" "$L"
grep -q "${READER:20}" "$L" && fail "token list --json shows a secret"
ok
lj() { jq -r --arg id "$1" ".[] | select(.id == \$id) | $2" "$L"; }
expect_eq "$(jq length "$L")" 5 "tokens listed"
expect_eq "$(lj "${ADMIN:3:16}" '.scope + " " + .principal + " " + (.expires_at // "never")')" \
  "admin admin never" "the first token"
expect_eq "$(lj "${READER:3:16}" '.scope + " " + .principal + " " + .label')" "read viewer dashboard" "read token"
expect_eq "$(lj "${CLINICIAN:3:16}" '.scope')" clinician "the default scope"
expect_eq "$(lj "${OPS:3:16}" '.scope + " " + (.expires_at // "never")')" "admin never" "--expires never"
# The default lifetime is 90 days, --expires 30d is 30 (to the day).
days() { echo $(( ($(date -d "$(lj "$1" .expires_at)" +%s) - $(date +%s) + 43200) / 86400 )); }
expect_eq "$(days "${CLINICIAN:3:16}")" 90 "default expiry in days"
expect_eq "$(days "${SHORT:3:16}")" 30 "--expires 30d"
expect_eq "$(lj "${READER:3:16}" '.last_used_at')" null "a new token's last use"

# --- scopes over HTTP -------------------------------------------------------------------------------
AUTH_TOKEN="$CLINICIAN"
S="$(create_session rat-1)"
req POST "/v1/sessions/$S/observations" '{"setting":{"amplitude":1},"outcome":{"ds":0.2},"status":"completed"}'
expect_status 201
req POST /v1/replays '{"subject":"r1","policy":"bao","rows":[{"subject":"r1","amplitude":0.5,"ds":0.1}]}'
expect_error 403 insufficient_scope
expect_json .error.details.required_scope '"admin"'
AUTH_TOKEN="$OPS"
req POST /v1/replays '{"subject":"r1","policy":"bao","rows":[{"subject":"r1","amplitude":0.5,"ds":0.1}]}'
[[ "$STATUS" != 403 && "$STATUS" != 401 ]] || fail "an admin token was refused a replay: $STATUS"
ok
# A read token of another principal: its own (empty) data only, and never a write.
AUTH_TOKEN="$READER"
req GET /v1/sessions
expect_status 200
expect_json '.items' '[]'
req GET "/v1/sessions/$S"
expect_error 404 not_found
req POST /v1/sessions '{"model_type":"admets","subject_id":"r"}'
expect_error 403 insufficient_scope
expect_header WWW-Authenticate 'Bearer error="insufficient_scope", scope="clinician"'
jbody .error.message | grep -q "'clinician'" || fail "the 403 does not name the scope: $(jbody .error.message)"
ok
# Same principal, read scope: it sees the clinician's session and cannot change it.
run_cli 0 token create --db "$DB" --name dr-a --scope read
AUTH_TOKEN="$(cat "$WORK/cli.out")"
req GET "/v1/sessions/$S/observations"
expect_status 200
expect_json '.items | length' 1
req POST "/v1/sessions/$S/archive"
expect_error 403 insufficient_scope
req PATCH "/v1/sessions/$S" '{"safety":{"hard_max":1}}'
expect_error 403 insufficient_scope
AUTH_TOKEN="$CLINICIAN"
req GET "/v1/sessions/$S"
expect_json .state '"active"'

# --- last use and the read audit (written in the background within milliseconds) ---------------
for ((i = 0; i < 100; i++)); do
  used="$(sql "$DB" "SELECT last_used_at IS NOT NULL FROM tokens WHERE token_id = '${CLINICIAN:3:16}'")"
  reads="$(sql "$DB" "SELECT count(*) FROM audit_log WHERE action = 'session.read' AND resource = '$S'")"
  [[ "$used" == 1 && "$reads" -ge 1 ]] && break
  sleep 0.05
done
expect_eq "$used" 1 "last_used_at of a used token"
expect_eq "$reads" 1 "audited session reads"
expect_eq "$(sql "$DB" "SELECT count(*) FROM audit_log a JOIN principals p ON p.id = a.principal_id
  WHERE a.action = 'observations.read' AND a.resource = '$S' AND p.name = 'dr-a'")" 1 "audited observation reads"
run_cli 0 token list --db "$DB" --json
[[ "$(jq -r --arg id "${CLINICIAN:3:16}" '.[] | select(.id == $id) | .last_used_at' "$WORK/cli.out")" =~ ^20 ]] ||
  fail "token list shows no last use"
ok

# --- revoke and expiry --------------------------------------------------------------------------------
run_cli 0 token revoke --db "$DB" "${CLINICIAN:3:16}"
req GET "/v1/sessions/$S"
expect_error 401 unauthenticated
jbody .error.message | grep -q revoked || fail "401 does not say revoked: $(jbody .error.message)"
ok
run_cli 0 token revoke --db "$DB" "${CLINICIAN:3:16}"
grep -q 'already revoked' "$WORK/cli.out" || fail "a second revoke"
ok
run_cli 1 token revoke --db "$DB" 0000000000000000
run_cli 2 token revoke --db "$DB"
run_cli 0 token list --db "$DB" --json
expect_eq "$(jq -r --arg id "${CLINICIAN:3:16}" '.[] | select(.id == $id) | .state' "$WORK/cli.out")" revoked "listed state"
AUTH_TOKEN="$SHORT"
req GET "/v1/sessions/$S"
expect_status 200
sql "$DB" "UPDATE tokens SET expires_at = '2001-01-01T00:00:00.000Z' WHERE token_id = '${SHORT:3:16}'"
req GET "/v1/sessions/$S"
expect_error 401 unauthenticated
jbody .error.message | grep -q expired || fail "401 does not say expired: $(jbody .error.message)"
ok
stop_server

# --- --first-token-file, --print-first-token --------------------------------------------------------
# A file that cannot be written stops serve, and no token is stored that nobody holds.
DB="$WORK/second.db"
run_cli 1 serve --db "$DB" --listen 127.0.0.1:0 --first-token-file "$WORK/keys/first"
grep -q 'keys/first' "$WORK/cli.err" || fail "serve does not say which file: $(cat "$WORK/cli.err")"
ok
[[ ! -e "$WORK/second.db.admin-token" ]] || fail "fell back to the default file"
ok
expect_eq "$(sql "$DB" 'SELECT count(*) FROM tokens')" 0 "tokens after a failed delivery"
mkdir -p "$WORK/keys"
start_server --first-token-file "$WORK/keys/first"
expect_eq "$FIRST_TOKEN_FILE" "$WORK/keys/first" "--first-token-file"
expect_eq "$(stat -c %a "$WORK/keys/first")" 600 "--first-token-file mode"
stop_server
DB="$WORK/third.db"
start_server --print-first-token
[[ -z "$FIRST_TOKEN_FILE" && "$TOKEN" =~ ^st_ && "$(grep -c '^st_' "$SERVER_OUT")" == 1 ]] ||
  fail "--print-first-token: file '$FIRST_TOKEN_FILE', stdout $(cat "$SERVER_OUT")"
ok
[[ ! -e "$DB.admin-token" ]] || fail "--print-first-token also wrote a file"
ok
stop_server
run_cli 2 serve --db "$WORK/fourth.db" --listen 127.0.0.1:0 --print-first-token --first-token-file "$WORK/f"
run_cli 2 serve --db "$WORK/fourth.db" --listen 127.0.0.1:0 --rate-burst 0

# --- 429: a principal over its rate ---------------------------------------------------------------
DB="$WORK/rate.db"
start_server --quiet --rate-limit 0.2 --rate-burst 3
for i in 1 2 3; do
  req GET /v1/sessions
  expect_status 200
done
req GET /v1/sessions
expect_error 429 rate_limited
get_header Retry-After
[[ "$HV" =~ ^[0-9]+$ && "$HV" -ge 1 && "$HV" -le 5 ]] || fail "Retry-After '$HV'"
ok
req GET /healthz
expect_status 200

# --- 429: too many failed authentications from one address ----------------------------------------
BAD="st_0000000000000000_$(printf 'e%.0s' {1..64})"
AUTH_TOKEN="$BAD"  # req sends exactly one Authorization header (a second one is a 400)
for ((i = 0; i < 20; i++)); do
  req GET /v1/model-types
  [[ "$STATUS" == 401 || "$STATUS" == 429 ]] || fail "bad token: HTTP $STATUS"
done
AUTH_TOKEN="$TOKEN"
for ((i = 0; i < 30; i++)); do
  curl -s -o /dev/null -H "Authorization: Bearer $BAD" "$BASE/v1/model-types"
done
# Refused before its token (or its principal's rate) is even looked at.
req GET /v1/model-types
expect_error 429 too_many_requests
get_header Retry-After
[[ "$HV" =~ ^[0-9]+$ && "$HV" -ge 1 && "$HV" -le 60 ]] || fail "Retry-After '$HV'"
ok
log_has '"level":"warn".*"msg":"authentication failed".*"address":"127.0.0.1"|"address":"127.0.0.1".*"msg":"authentication failed"'
log_has '"msg":"authentication refused for this address: too many failures"'
grep -q "$(printf 'e%.0s' {1..64})" "$SERVER_ERR" && fail "a presented secret is in the log"
ok
lines="$(grep -c '"msg":"authentication' "$SERVER_ERR" || true)"
[[ "$lines" -le 3 ]] || fail "50 failures wrote $lines log lines"
ok

finish
