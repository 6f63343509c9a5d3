#!/usr/bin/env bash
# TLS (issue 14): `serve --tls-cert --tls-key` serves HTTPS only; TLS 1.1, non-ECDHE and non-AEAD
# suites and renegotiation are refused; a client that never finishes the handshake is cut;
# SIGHUP swaps in a new certificate for new connections, and a bad new certificate keeps the
# old one; a bad certificate at start is fatal. Also: SIGHUP without TLS does not kill the
# server, and the image's entrypoint chooses TLS exactly when a certificate is mounted.
source "$(dirname "$0")/lib.sh" "$1"
command -v openssl >/dev/null || { echo "openssl (CLI) is required" >&2; exit 2; }
ENTRYPOINT="$(cd "$(dirname "$0")/../../docker" && pwd)/entrypoint.sh"

# make_cert NAME: a self-signed P-256 certificate for localhost / 127.0.0.1 in $WORK/NAME.{crt,key}.
make_cert() {
  openssl req -x509 -newkey ec -pkeyopt ec_paramgen_curve:P-256 -nodes -days 2 \
    -subj "/CN=localhost" -addext "subjectAltName=DNS:localhost,IP:127.0.0.1" \
    -keyout "$WORK/$1.key" -out "$WORK/$1.crt" 2>"$WORK/openssl.err" ||
    fail "openssl req: $(cat "$WORK/openssl.err")"
}
file_fp() { openssl x509 -noout -fingerprint -sha256 -in "$1" | sed 's/^.*=//'; }
# served_fp: the fingerprint of the certificate a new connection gets.
served_fp() {
  openssl s_client -connect "127.0.0.1:$PORT" -servername localhost </dev/null 2>/dev/null |
    openssl x509 -noout -fingerprint -sha256 2>/dev/null | sed 's/^.*=//'
}
# s_client_try ARGS...: a handshake with extra s_client ARGS; its output in $WORK/s_client.out.
# The client side runs with a configuration that allows everything down to TLS 1.0 at security
# level 0, so whatever is refused is refused by the server.
cat >"$WORK/permissive.cnf" <<'EOF'
openssl_conf = openssl_init
[openssl_init]
ssl_conf = ssl_sect
[ssl_sect]
system_default = system_default_sect
[system_default_sect]
MinProtocol = TLSv1
CipherString = ALL:@SECLEVEL=0
EOF
s_client_try() {
  set +e
  OPENSSL_CONF="$WORK/permissive.cnf" timeout 10 openssl s_client -connect "127.0.0.1:$PORT" \
    -servername localhost "$@" </dev/null >"$WORK/s_client.out" 2>&1
  S_CLIENT_RC=$?
  set -e
}

# --- a bad certificate at start is fatal; half a pair is a usage error -----------------------
make_cert a
echo "not a certificate" >"$WORK/garbage.pem"
set +e
"$SAFETUNE" serve --db "$DB" --listen 127.0.0.1:0 --tls-cert "$WORK/garbage.pem" \
  --tls-key "$WORK/a.key" >"$WORK/bad.out" 2>"$WORK/bad.err"
rc=$?
"$SAFETUNE" serve --db "$DB" --listen 127.0.0.1:0 --tls-cert "$WORK/a.crt" >"$WORK/half.out" 2>&1
rc_half=$?
set -e
expect_eq "$rc" 1 "serve with an unreadable certificate exits 1"
grep -q "cannot read the TLS certificate" "$WORK/bad.err" || fail "no reason given: $(cat "$WORK/bad.err")"
ok
expect_eq "$rc_half" 2 "serve with --tls-cert but no --tls-key exits 2"

# --- HTTPS ---------------------------------------------------------------------------------------
cp "$WORK/a.crt" "$WORK/tls.crt"
cp "$WORK/a.key" "$WORK/tls.key"
start_server --tls-cert "$WORK/tls.crt" --tls-key "$WORK/tls.key"
BASE="https://127.0.0.1:$PORT"
export CURL_CA_BUNDLE="$WORK/a.crt"  # curl (and so req) trusts exactly this certificate
# A client that connects and never starts the handshake (checked at the end: cut after 10 s).
exec {silent}<>"/dev/tcp/127.0.0.1/$PORT"
silent_since=$SECONDS

log_has "\"msg\":\"TLS certificate loaded\".*\"sha256_fingerprint\":\"$(file_fp "$WORK/a.crt")\""
expect_eq "$(served_fp)" "$(file_fp "$WORK/a.crt")" "served certificate"
req GET /healthz
expect_status 200
expect_header X-Content-Type-Options nosniff
S="$(create_session tls-rat)"
req GET "/v1/sessions/$S"
expect_status 200
expect_json .subject_id '"tls-rat"'

# Plain HTTP to the TLS port gets no answer, and the server carries on.
set +e
curl -sS --max-time 5 -o /dev/null "http://127.0.0.1:$PORT/healthz" 2>/dev/null
rc=$?
set -e
[[ $rc -ne 0 ]] || fail "plain HTTP was answered on the TLS port"
ok

# Protocol versions and suites.
s_client_try -tls1_1
[[ $S_CLIENT_RC -ne 0 ]] || fail "a TLS 1.1 handshake succeeded: $(head -c 600 "$WORK/s_client.out")"
ok
grep -q "alert protocol version" "$WORK/s_client.out" ||
  fail "TLS 1.1 was not refused by the server: $(head -c 600 "$WORK/s_client.out")"
ok
set +e
curl -sS --max-time 5 -o /dev/null --tlsv1.1 --tls-max 1.1 "$BASE/healthz" 2>/dev/null
rc=$?
set -e
[[ $rc -ne 0 ]] || fail "curl --tls-max 1.1 got an answer"
ok
for suite in ECDHE-ECDSA-AES128-SHA ECDHE-ECDSA-AES256-SHA384 AES128-GCM-SHA256; do
  s_client_try -tls1_2 -cipher "$suite"
  [[ $S_CLIENT_RC -ne 0 ]] || fail "TLS 1.2 with $suite (CBC or no ECDHE) succeeded"
  ok
done
s_client_try -tls1_2 -cipher ECDHE-ECDSA-AES128-GCM-SHA256
grep -q "Cipher is ECDHE-ECDSA-AES128-GCM-SHA256" "$WORK/s_client.out" ||
  fail "TLS 1.2 with ECDHE + AES-GCM failed: $(head -c 600 "$WORK/s_client.out")"
ok
s_client_try -tls1_3
grep -q "New, TLSv1.3" "$WORK/s_client.out" || fail "TLS 1.3 failed: $(head -c 600 "$WORK/s_client.out")"
ok
# Renegotiation ("R" on s_client's stdin renegotiates a TLS 1.2 session) is refused.
set +e
(printf 'R\n'; sleep 3) | OPENSSL_CONF="$WORK/permissive.cnf" timeout 10 openssl s_client \
  -connect "127.0.0.1:$PORT" -tls1_2 >"$WORK/reneg.out" 2>&1
set -e
grep -q "RENEGOTIATING" "$WORK/reneg.out" || fail "s_client did not try to renegotiate: $(tail -c 600 "$WORK/reneg.out")"
ok
grep -q "no renegotiation" "$WORK/reneg.out" || fail "renegotiation was not refused: $(tail -c 600 "$WORK/reneg.out")"
ok

# The image's healthcheck probes the same way.
SAFETUNE_TLS_CERT="$WORK/tls.crt" SAFETUNE_TLS_KEY="$WORK/tls.key" SAFETUNE_LISTEN="127.0.0.1:$PORT" \
  sh "$ENTRYPOINT" healthcheck >/dev/null || fail "entrypoint healthcheck over TLS failed"
ok

# A body over --max-body is answered 413 over TLS too (the lingering close sends close_notify
# first, then drains).
head -c 2000000 /dev/zero | tr '\0' ' ' >"$WORK/big.json"
req POST /v1/sessions "" -H 'Content-Type: application/json' --data-binary "@$WORK/big.json"
expect_error 413 payload_too_large

# --- SIGHUP reload ------------------------------------------------------------------------------
# A connection opened before the reload keeps working on its own certificate afterwards.
mkfifo "$WORK/old-conn.in"
openssl s_client -quiet -connect "127.0.0.1:$PORT" -servername localhost \
  <"$WORK/old-conn.in" >"$WORK/old-conn.out" 2>"$WORK/old-conn.err" &
ALL_PIDS+=("$!")
exec {old_conn}>"$WORK/old-conn.in"
for ((i = 0; i < 200; i++)); do
  grep -q 'depth=0' "$WORK/old-conn.err" 2>/dev/null && break  # the handshake is done
  sleep 0.05
done
grep -q 'depth=0' "$WORK/old-conn.err" || fail "the long-lived connection did not finish its handshake"
ok
make_cert b
cp "$WORK/b.crt" "$WORK/tls.crt"
cp "$WORK/b.key" "$WORK/tls.key"
kill -HUP "$SERVER_PID"
fp=""
for ((i = 0; i < 100; i++)); do
  fp="$(served_fp)"
  [[ "$fp" == "$(file_fp "$WORK/b.crt")" ]] && break
  sleep 0.05
done
expect_eq "$fp" "$(file_fp "$WORK/b.crt")" "served certificate after SIGHUP"
log_has "\"msg\":\"TLS certificate reloaded\".*\"sha256_fingerprint\":\"$(file_fp "$WORK/b.crt")\""
set +e
curl -sS --max-time 5 -o /dev/null "$BASE/healthz" 2>/dev/null
rc=$?
set -e
expect_eq "$rc" 60 "a client trusting only the old certificate no longer verifies the server"
export CURL_CA_BUNDLE="$WORK/b.crt"
req GET /healthz
expect_status 200
printf 'GET /healthz HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n' >&"$old_conn"
for ((i = 0; i < 100; i++)); do
  grep -q '"status":"ok"' "$WORK/old-conn.out" 2>/dev/null && break
  sleep 0.05
done
grep -q '^HTTP/1.1 200 OK' "$WORK/old-conn.out" ||
  fail "a connection from before the reload was not served: $(cat "$WORK/old-conn.out" "$WORK/old-conn.err")"
ok
exec {old_conn}>&-

# A broken certificate, then a key that does not match: both keep b, and say why.
echo "not a certificate" >"$WORK/tls.crt"
kill -HUP "$SERVER_PID"
for ((i = 0; i < 100; i++)); do
  grep -q '"msg":"TLS reload failed' "$SERVER_ERR" && break
  sleep 0.05
done
log_has '"level":"error".*"msg":"TLS reload failed; new connections keep the previous certificate"'
make_cert c
cp "$WORK/c.crt" "$WORK/tls.crt"  # with b's key
kill -HUP "$SERVER_PID"
for ((i = 0; i < 100; i++)); do
  grep -q 'key values mismatch' "$SERVER_ERR" && break
  sleep 0.05
done
log_has 'key values mismatch.*"msg":"TLS reload failed'
kill -0 "$SERVER_PID" 2>/dev/null || fail "the server died on a bad reload"
ok
expect_eq "$(served_fp)" "$(file_fp "$WORK/b.crt")" "served certificate after failed reloads"
req GET "/v1/sessions/$S"
expect_status 200

# The silent client has been cut by the handshake timeout (10 s), not by anything we did.
set +e
read -r -t $((25 - (SECONDS - silent_since))) -u "$silent" _
rc=$?
set -e
[[ $rc -ne 0 && $rc -le 128 ]] || fail "a client that never sent a ClientHello is still connected (read rc $rc)"
ok
exec {silent}>&-
log_has '"msg":"TLS handshake failed"'
stop_server
expect_eq "$EXIT_CODE" 0 "graceful exit over TLS"

# --- without TLS: SIGHUP is harmless -------------------------------------------------------------
unset CURL_CA_BUNDLE
start_server
kill -HUP "$SERVER_PID"
for ((i = 0; i < 100; i++)); do
  grep -q 'no TLS certificate to reload' "$SERVER_ERR" && break
  sleep 0.05
done
log_has 'SIGHUP received: no TLS certificate to reload'
req GET /healthz
expect_status 200
stop_server
expect_eq "$EXIT_CODE" 0 "graceful exit after SIGHUP"

# --- the image's entrypoint ----------------------------------------------------------------------
entry() {
  SAFETUNE_ENTRYPOINT_DRY_RUN=1 SAFETUNE_BIN=safetune env "$@" sh "$ENTRYPOINT" serve --quiet |
    tr '\n' ' '
}
expect_eq "$(entry -u SAFETUNE_TLS_CERT -u SAFETUNE_TLS_KEY)" \
  "safetune serve --db /var/lib/safetune/safetune.db --listen 127.0.0.1:8080 --quiet " \
  "entrypoint without a certificate: plain HTTP on loopback only"
expect_eq "$(entry SAFETUNE_TLS_CERT="$WORK/b.crt" SAFETUNE_TLS_KEY="$WORK/b.key")" \
  "safetune serve --db /var/lib/safetune/safetune.db --listen 0.0.0.0:8443 --tls-cert $WORK/b.crt --tls-key $WORK/b.key --quiet " \
  "entrypoint with a certificate: HTTPS on all addresses"
set +e
SAFETUNE_ENTRYPOINT_DRY_RUN=1 SAFETUNE_TLS_CERT="$WORK/b.crt" SAFETUNE_TLS_KEY="$WORK/missing.key" \
  sh "$ENTRYPOINT" serve >/dev/null 2>"$WORK/entry.err"
rc=$?
set -e
expect_eq "$rc" 2 "entrypoint with a certificate but no key refuses to start"
finish
