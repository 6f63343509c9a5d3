#!/usr/bin/env bash
# A database that becomes read-only under a running server. The database file and its WAL are
# made immutable (chattr +i), which binds root too, unlike chmod 0444 (the sandbox runs tests as
# root). Then /readyz turns 503 storage_unavailable within a few seconds, a write answers 503
# storage_unavailable with Retry-After (never 500 internal), reads still work, and once the
# files are writable again /readyz is 200 and writes work, with nothing lost or doubled.
# Without chattr +i (not root, or a file system without it) a non-root run checks readiness with
# chmod 0444 on the file and 0555 on its directory instead (the server's open descriptors may
# still write then, so only readiness is checked); as root without chattr it skips (exit 77).
source "$(dirname "$0")/lib.sh" "$1"
command -v sqlite3 >/dev/null || { echo "sqlite3 (CLI) is required" >&2; exit 2; }

DBDIR="$WORK/dbdir"
mkdir -p "$DBDIR"
DB="$DBDIR/test.db"
MODE=""
touch "$WORK/probe-file"
if command -v chattr >/dev/null && chattr +i "$WORK/probe-file" 2>/dev/null; then
  chattr -i "$WORK/probe-file"
  MODE=immutable
elif [[ $(id -u) -ne 0 ]]; then
  MODE=chmod
else
  echo "SKIP: chattr +i is not permitted here and chmod does not bind root" >&2
  exit 77
fi

make_writable() {
  if [[ $MODE == immutable ]]; then
    chattr -i "$DB" "$DB-wal" 2>/dev/null || true
  else
    chmod 0700 "$DBDIR" 2>/dev/null || true
    chmod 0600 "$DB" 2>/dev/null || true
  fi
}
# Immutable files cannot be removed: undo before lib.sh's cleanup deletes $WORK.
trap 'rc=$?; set +e; make_writable; (exit $rc); _cleanup' EXIT

# wait_ready STATUS: polls /readyz (<= 10 s) until it answers STATUS.
wait_ready() {
  local i
  for ((i = 0; i < 100; i++)); do
    req GET /readyz
    [[ "$STATUS" == "$1" ]] && return 0
    sleep 0.1
  done
  fail "/readyz did not turn $1 within 10 s (last: $STATUS $(head -c 300 "$BODY"))"
}

OBS='{"setting":{"amplitude":0.5},"outcome":{"ds":0.3},"status":"completed"}'
start_server
S="$(create_session rat-ro)"
req POST "/v1/sessions/$S/observations" "$OBS"
expect_status 201
wait_ready 200
ok

if [[ $MODE == immutable ]]; then
  chattr +i "$DB" "$DB-wal"
else
  chmod 0444 "$DB"
  chmod 0555 "$DBDIR"
fi

wait_ready 503
ok
expect_error 503 storage_unavailable
[[ -n "$(header Retry-After)" ]] || fail "/readyz storage 503 without Retry-After"
ok
jbody .error.message | grep -q 'read-only' || fail "/readyz does not say read-only: $(jbody .error.message)"
ok
jbody .error.message | grep -q "$WORK" && fail "/readyz leaks the database path: $(jbody .error.message)"
ok
req GET /metrics
grep -Eq '^safetune_ready 0$' "$BODY" || fail "safetune_ready is not 0"
ok
log_has '"fault":"read_only".*"msg":"storage probe: not ready"'

if [[ $MODE == immutable ]]; then
  for i in 1 2 3; do
    req POST "/v1/sessions/$S/observations" "$OBS"
    expect_error 503 storage_unavailable
    [[ -n "$(header Retry-After)" ]] || fail "write 503 without Retry-After"
    ok
  done
  log_has '"msg":"storage fault"'
fi
req GET "/v1/sessions/$S"
expect_status 200
req GET "/v1/sessions/$S/observations"
expect_status 200

make_writable
wait_ready 200
ok
req POST "/v1/sessions/$S/observations" "$OBS"
expect_status 201
req GET "/v1/sessions/$S/observations"
expect_status 200
expect_json '.items | length' 2
expect_json '[.items[].seq]' '[1,2]'
if [[ $MODE == immutable ]]; then
  n500="$(grep -c '"status":500' "$SERVER_ERR" || true)"
  expect_eq "$n500" 0 "500 responses"
fi

stop_server
expect_eq "$EXIT_CODE" 0 "serve exit code"
expect_eq "$(sqlite3 "$DB" 'PRAGMA integrity_check')" ok "integrity after the read-only spell"
expect_eq "$(sqlite3 "$DB" "SELECT count(*) FROM observations")" 2 "observations stored"
finish
