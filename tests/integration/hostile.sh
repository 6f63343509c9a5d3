#!/usr/bin/env bash
# Issue 14's critical defects, over real sockets: one unauthenticated request with a non-UTF-8 byte
# (in the target, a %-decoded query, a JSON body or key) aborted the server (exit 134), and deeply
# nested JSON crashed it (50,000 levels: SIGSEGV) or took gigabytes (30,000 levels: 2.2 GB RSS).
# Each request below must get a JSON 400 and leave the same process serving, with flat memory.
source "$(dirname "$0")/lib.sh" "$1"

start_server --quiet

# raw_request BYTES: sends BYTES (printf format) on a fresh connection, reads the answer into $BODY
# (headers and body) and sets STATUS from the status line.
raw_request() {
  exec 3<>"/dev/tcp/127.0.0.1/$PORT"
  printf "$1" >&3
  timeout 10 cat <&3 >"$BODY" || true
  exec 3<&-
  STATUS="$(head -n 1 "$BODY" | awk '{print $2}')"
}

alive() {
  kill -0 "$SERVER_PID" 2>/dev/null || fail "the server died: $(tail -n 5 "$SERVER_ERR")"
  local code
  code="$(curl -sS -o /dev/null -w '%{http_code}' --max-time 10 "$BASE/healthz")" ||
    fail "healthz unreachable after a hostile request"
  [[ "$code" == 200 ]] || fail "healthz answered $code"
  ok
}

# A raw 0xFF in the target, without a token.
raw_request 'GET /\xff HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n'
[[ "$STATUS" == 400 ]] || fail "GET /<0xFF>: expected 400, got '$STATUS'"
grep -q '"invalid_encoding"' "$BODY" || fail "GET /<0xFF>: no invalid_encoding code"
ok
alive
raw_request 'GET /v1/sessions/\xc3\x28 HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n'
[[ "$STATUS" == 400 ]] || fail "bad UTF-8 path segment: expected 400, got '$STATUS'"
alive

# %-decoded query keys and values, with and without a token.
for q in '%FF=1' 'subject=%C3' 'page_token=%ED%A0%80'; do
  AUTH_TOKEN=""
  req GET "/v1/sessions?$q"
  [[ "$STATUS" == 400 || "$STATUS" == 401 ]] || fail "?$q anonymous: got $STATUS"
  ok
  AUTH_TOKEN="$TOKEN"
  req GET "/v1/sessions?$q"
  expect_error 400 invalid_encoding
  alive
done

# JSON bodies and keys with 0xFF, authenticated (the body is parsed only after authentication).
printf '{"model_type":"admets","subject_id":"\xff"}' >"$WORK/ff_value.json"
printf '{"\xff":1}' >"$WORK/ff_key.json"
for f in ff_value ff_key; do
  req POST /v1/sessions "" -H 'Content-Type: application/json' --data-binary "@$WORK/$f.json"
  expect_error 400 invalid_json
  alive
done
# A replay subject that is not UTF-8.
printf 'subject,amplitude,ds\n\xff,1,0.1\n' >"$WORK/ff.csv"
req POST '/v1/replays?subject=r&policy=random' "" -H 'Content-Type: text/csv' --data-binary "@$WORK/ff.csv"
expect_error 400 invalid_encoding
alive

# Deep nesting: 50,000 and 300,000 levels on every JSON route; memory stays flat.
rss_kb() { awk '/^VmRSS/ {print $2}' "/proc/$SERVER_PID/status"; }
req POST /v1/sessions '{"model_type":"admets","subject_id":"deep"}'
expect_status 201
SID="$(jbody .id)"
rss_before="$(rss_kb)"
for levels in 50000 300000; do
  { printf '{"a":'; head -c "$levels" /dev/zero | tr '\0' '['; head -c "$levels" /dev/zero | tr '\0' ']'; printf '}'; } >"$WORK/deep.json"
  for path in /v1/sessions "/v1/sessions/$SID/observations" "/v1/sessions/$SID/suggestions" /v1/replays; do
    req POST "$path" "" -H 'Content-Type: application/json' --data-binary "@$WORK/deep.json"
    expect_error 400 json_too_deep
  done
  req PATCH "/v1/sessions/$SID" "" -H 'Content-Type: application/json' --data-binary "@$WORK/deep.json"
  expect_error 400 json_too_deep
  alive
done
rss_after="$(rss_kb)"
(( rss_after - rss_before < 65536 )) || fail "RSS grew from $rss_before kB to $rss_after kB on deep JSON"
ok

# Duplicate keys are refused, not resolved by "last wins".
req POST /v1/sessions '{"model_type":"admets","subject_id":"a","subject_id":"b"}'
expect_error 400 duplicate_key subject_id

# Nothing of the above was written: only the one session created on purpose.
req GET /v1/sessions
expect_status 200
expect_json '.items | length' 1
finish
