#!/usr/bin/env bash
# Bad requests over real HTTP: malformed JSON, wrong types, missing and unknown fields,
# non-finite numbers, out-of-range values, unknown route (404), wrong method (405 + Allow),
# wrong content type (415), oversized bodies (413, default 1 MiB and a smaller --max-body),
# X-Request-Id echo. After all of it, nothing was written.
source "$(dirname "$0")/lib.sh" "$1"

start_server --quiet

create() { req POST /v1/sessions "$1"; }

# --- malformed bodies -----------------------------------------------------------------------------
create '{"model_type":"admets",'
expect_error 400 invalid_json
create 'not json at all'
expect_error 400 invalid_json
create '[1,2,3]'
expect_error 400 invalid_argument
create '"admets"'
expect_error 400 invalid_argument
# An overflowing literal parses to infinity in most decoders; it must be refused, not stored.
create '{"model_type":"admets","subject_id":"r","lambda":1e999}'
expect_error 400 non_finite_number
create '{"model_type":"admets","subject_id":"r","safety":{"threshold":-1e999}}'
expect_error 400 non_finite_number
create '{"model_type":"admets","subject_id":"r","lambda":NaN}'
expect_error 400 invalid_json
create '{"model_type":"admets","subject_id":"r","lambda":Infinity}'
expect_error 400 invalid_json

# --- missing, unknown, wrongly typed ---------------------------------------------------------------
create '{"subject_id":"r"}'
expect_error 400 missing_field model_type
create '{"model_type":"admets"}'
expect_error 400 missing_field subject_id
create '{"model_type":"admets","subject_id":null}'
expect_error 400 missing_field subject_id
create '{"model_type":"admets","subject_id":"r","subjet":"x"}'
expect_error 400 unknown_field subjet
create '{"model_type":"admets","subject_id":42}'
expect_error 400 invalid_type subject_id
create '{"model_type":["admets"],"subject_id":"r"}'
expect_error 400 invalid_type model_type
create '{"model_type":"admets","subject_id":"r","seed":1.5}'
expect_error 400 invalid_type seed
create '{"model_type":"admets","subject_id":"r","seed":"7"}'
expect_error 400 invalid_type seed
create '{"model_type":"admets","subject_id":"r","name":true}'
expect_error 400 invalid_type name
create '{"model_type":"admets","subject_id":"r","lambda":"big"}'
expect_error 400 "invalid_argument|invalid_type" lambda
create '{"model_type":"admets","subject_id":"r","space":[0,4]}'
expect_error 400 "invalid_argument|invalid_type" space
create '{"model_type":"admets","subject_id":"r","space":{"amplitude":4}}'
expect_error 400 "invalid_argument|invalid_type" space.amplitude
create '{"model_type":"admets","subject_id":"r","space":{"frequency":{"max":130}}}'
expect_error 400 "invalid_argument|unknown_field" space.frequency
create '{"model_type":"admets","subject_id":"r","space":{"amplitude":{"max":4,"unit":"mV"}}}'
expect_error 400 "invalid_argument|unknown_field" space.amplitude.unit
create '{"model_type":"admets","subject_id":"r","safety":{"epsilon":"small"}}'
expect_error 400 "invalid_argument|invalid_type" safety.epsilon
create '{"model_type":"admets","subject_id":"r","safety":{"epsilon":null}}'
expect_error 400 "invalid_argument|invalid_type" safety.epsilon
create '{"model_type":"admets","subject_id":"r","safety":{"eps":0.1}}'
expect_error 400 "invalid_argument|unknown_field" safety.eps

# --- well-formed but out of range (422) ----------------------------------------------------------
create '{"model_type":"bogus","subject_id":"r"}'
expect_error 422 invalid_value model_type
create '{"model_type":"admets","subject_id":""}'
expect_error 422 invalid_value subject_id
create "{\"model_type\":\"admets\",\"subject_id\":\"$(printf 'x%.0s' {1..129})\"}"
expect_error 422 invalid_value subject_id
create '{"model_type":"admets","subject_id":"a\u0001b"}'
expect_error 422 invalid_value subject_id
create '{"model_type":"admets","subject_id":"r","seed":-1}'
expect_error 422 invalid_value seed
create '{"model_type":"admets","subject_id":"r","seed":18446744073709551615}'
expect_error 422 invalid_value seed
create '{"model_type":"admets","subject_id":"r","lambda":-0.5}'
expect_error 422 invalid_value lambda
create '{"model_type":"admets","subject_id":"r","safety":{"epsilon":0}}'
expect_error 422 invalid_value safety.epsilon
create '{"model_type":"admets","subject_id":"r","safety":{"epsilon":0.51}}'
expect_error 422 invalid_value safety.epsilon
create '{"model_type":"admets","subject_id":"r","safety":{"threshold":1.5}}'
expect_error 422 invalid_value safety.threshold
create '{"model_type":"admets","subject_id":"r","safety":{"hard_max":4.5}}'
expect_error 422 invalid_value safety.hard_max
create '{"model_type":"admets","subject_id":"r","safety":{"max_step":-1}}'
expect_error 422 invalid_value safety.max_step
create '{"model_type":"admets","subject_id":"r","space":{"amplitude":{"min":3,"max":2}}}'
expect_error 422 invalid_value space.amplitude.max
create '{"model_type":"admets","subject_id":"r","space":{"amplitude":{"max":25}}}'
expect_error 422 invalid_value space.amplitude.max
create '{"model_type":"admets","subject_id":"r","space":{"amplitude":{"step":0}}}'
expect_error 422 invalid_value space.amplitude.step
create '{"model_type":"admets","subject_id":"r","space":{"amplitude":{"max":20,"step":0.001}}}'
expect_error 422 invalid_value space.amplitude.step
# The boundaries themselves are accepted.
create '{"model_type":"admets","subject_id":"edge","safety":{"epsilon":0.5,"threshold":-1,"hard_max":4}}'
expect_status 201

# --- routing -------------------------------------------------------------------------------------
req GET /v2/sessions
expect_error 404 not_found
req GET /v1/sessions/ses_x/recommendations
expect_error 404 not_found
req GET /nowhere
expect_error 404 not_found
req GET /                      # the console's address (issue 15): a redirect, not a 404
expect_status 302
expect_header Location /ui/
req DELETE /v1/sessions
expect_error 405 method_not_allowed
expect_allow 'POST, GET'
req DELETE "/v1/sessions/ses_000000000000000000000000"
expect_error 405 method_not_allowed
expect_allow 'GET, PATCH'
req GET "/v1/sessions/ses_000000000000000000000000/archive"
expect_error 405 method_not_allowed
expect_allow 'POST'
req POST /healthz '{}'
expect_error 405 method_not_allowed
expect_allow 'GET'
req PUT /v1/model-types '{}'
expect_error 405 method_not_allowed

# --- content type --------------------------------------------------------------------------------
req POST /v1/sessions '' --data-binary '{"model_type":"admets","subject_id":"r"}' -H 'Content-Type: text/plain'
expect_error 415 unsupported_media_type
req POST /v1/sessions '' --data-binary '{"model_type":"admets","subject_id":"r"}' -H 'Content-Type: application/x-www-form-urlencoded'
expect_error 415 unsupported_media_type
req POST /v1/sessions '' --data-binary '{"model_type":"admets","subject_id":"ct"}' -H 'Content-Type: Application/JSON; charset=utf-8'
expect_status 201

# --- body limit ----------------------------------------------------------------------------------
BIG="$WORK/big.json"
# A syntactically fine object just over 1 MiB. Sent with Expect: 100-continue (curl adds it to
# large uploads anyway): the 413 comes before the body is sent. Without it, the server closes
# the socket while the body still arrives and the client may see a reset instead of the 413.
{ printf '{"model_type":"admets","subject_id":"r","name":"'; head -c 1048600 /dev/zero | tr '\0' 'x'; printf '"}'; } >"$BIG"
req POST /v1/sessions '' -H 'Content-Type: application/json' -H 'Expect: 100-continue' --data-binary "@$BIG"
expect_error 413 payload_too_large
req POST "/v1/sessions/ses_000000000000000000000000/observations" '' -H 'Content-Type: application/json' \
  -H 'Expect: 100-continue' --data-binary "@$BIG"
expect_error 413 payload_too_large
# Just under the limit is read (and then refused by validation: the name is too long).
{ printf '{"model_type":"admets","subject_id":"r","name":"'; head -c 1000000 /dev/zero | tr '\0' 'x'; printf '"}'; } >"$BIG"
req POST /v1/sessions '' -H 'Content-Type: application/json' --data-binary "@$BIG"
expect_error 422 invalid_value name
# The server is still fine afterwards.
req GET /healthz
expect_status 200

# --- X-Request-Id ------------------------------------------------------------------------------
req GET /healthz '' -H 'X-Request-Id: trace-abc.123_X'
expect_status 200
expect_header X-Request-Id 'trace-abc.123_X'
req GET /v1/sessions/ses_000000000000000000000000 '' -H 'X-Request-Id: my-req-42'
expect_error 404 not_found
expect_header X-Request-Id 'my-req-42'
expect_json '.error.request_id' '"my-req-42"'
# An unusable client id is replaced by a generated one.
req GET /healthz '' -H 'X-Request-Id: bad id with spaces'
rid="$(header X-Request-Id)"
[[ -n "$rid" && "$rid" != 'bad id with spaces' ]] || fail "invalid X-Request-Id was echoed: '$rid'"
ok
req GET /healthz
rid1="$(header X-Request-Id)"
req GET /healthz
rid2="$(header X-Request-Id)"
[[ -n "$rid1" && "$rid1" != "$rid2" ]] || fail "generated request ids are not unique: '$rid1' '$rid2'"
ok

# --- nothing from the failures above was written -----------------------------------------------
req GET /v1/sessions
expect_json '[.items[].subject_id]' '["edge","ct"]'

# --- a smaller --max-body -------------------------------------------------------------------------
stop_server
expect_eq "$EXIT_CODE" 0 "exit code after SIGTERM"
start_server --quiet --max-body 2048
{ printf '{"model_type":"admets","subject_id":"r","name":"'; head -c 3000 /dev/zero | tr '\0' 'x'; printf '"}'; } >"$BIG"
req POST /v1/sessions '' -H 'Content-Type: application/json' -H 'Expect: 100-continue' --data-binary "@$BIG"
expect_error 413 payload_too_large
expect_json '.error.message | test("2048")' 'true'
req POST /v1/sessions '{"model_type":"admets","subject_id":"small"}'
expect_status 201
req GET /metrics
expect_status 200
grep -q '^safetune_http_rejected_total{reason="body_too_large"} 1$' "$BODY" || fail "413 not counted in /metrics"
ok

finish
