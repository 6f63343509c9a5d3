#!/usr/bin/env bash
# A full disk under a running server: the database lives on a small tmpfs that is then filled.
# /readyz turns 503 storage_unavailable within a few seconds, every write answers 503
# storage_unavailable with Retry-After (never 500 internal) and stores nothing, reads still work;
# once space is freed /readyz is 200 again and writes work, with nothing lost or doubled.
# Needs root and mount (tmpfs); skips (exit 77) where that is not allowed. The same faults are
# covered without root by the unit tests' injecting VFS (ApiStorageFaultTest).
source "$(dirname "$0")/lib.sh" "$1"
command -v sqlite3 >/dev/null || { echo "sqlite3 (CLI) is required" >&2; exit 2; }

DISK="$WORK/disk"
mkdir -p "$DISK"
if ! mount -t tmpfs -o size=16m,mode=0700 tmpfs "$DISK" 2>/dev/null; then
  echo "SKIP: cannot mount a tmpfs here (needs root)" >&2
  exit 77
fi
# Unmount after the servers are gone (lazily, in case something still holds a file).
_storage_cleanup() {
  local rc=$? pid
  set +e
  for pid in "${ALL_PIDS[@]:-}"; do
    [[ -n "$pid" ]] && kill -9 "$pid" 2>/dev/null && wait "$pid" 2>/dev/null
  done
  umount -l "$DISK" 2>/dev/null
  (exit $rc)
  _cleanup
}
trap _storage_cleanup EXIT
DB="$DISK/test.db"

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
S="$(create_session rat-full)"
req POST "/v1/sessions/$S/observations" "$OBS" -H 'Idempotency-Key: before-full'
expect_status 201
wait_ready 200
ok

# Fill the disk to the last byte (dd stops at ENOSPC).
dd if=/dev/zero of="$DISK/filler" bs=64k >/dev/null 2>&1 || true
expect_eq "$(df --output=avail -B1 "$DISK" | tail -n 1 | tr -d ' ')" 0 "free bytes on the filled tmpfs"

wait_ready 503
ok
expect_error 503 storage_unavailable
[[ -n "$(header Retry-After)" ]] || fail "/readyz storage 503 without Retry-After"
ok
jbody .error.message | grep -q 'full' || fail "/readyz does not say full: $(jbody .error.message)"
ok
log_has '"fault":"full".*"msg":"storage probe: not ready"'

for i in 1 2 3 4 5; do
  req POST "/v1/sessions/$S/observations" "$OBS" -H "Idempotency-Key: while-full-$i"
  expect_error 503 storage_unavailable
  [[ -n "$(header Retry-After)" ]] || fail "write 503 without Retry-After"
  ok
  jbody .error.message | grep -q 'full' || fail "the write's 503 does not say full: $(jbody .error.message)"
  ok
done
req POST /v1/sessions '{"model_type":"admets","subject_id":"rat-full-2"}'
expect_error 503 storage_unavailable
log_has '"fault":"full".*"msg":"storage fault"'
req GET "/v1/sessions/$S/observations"
expect_status 200
expect_json '.items | length' 1

rm -f "$DISK/filler"
wait_ready 200
ok
req POST "/v1/sessions/$S/observations" "$OBS" -H 'Idempotency-Key: after-full'
expect_status 201
expect_json .seq 2
req GET "/v1/sessions/$S/observations"
expect_json '[.items[].idempotency_key // empty]' '["before-full","after-full"]'
n500="$(grep -c '"status":500' "$SERVER_ERR" || true)"
expect_eq "$n500" 0 "500 responses"

stop_server
expect_eq "$EXIT_CODE" 0 "serve exit code"
expect_eq "$(sqlite3 "$DB" 'PRAGMA integrity_check')" ok "integrity after the full disk"
expect_eq "$(sqlite3 "$DB" "SELECT group_concat(idempotency_key, ',') FROM (SELECT idempotency_key FROM observations ORDER BY seq)")" \
  "before-full,after-full" "observations stored"
finish
