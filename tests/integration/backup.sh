#!/usr/bin/env bash
# `safetune backup` while the server is writing, and `safetune restore`.
# A writer loop posts observations (each with its own Idempotency-Key) and records every one the
# server acknowledged; the backup runs in the middle of it. Every observation acknowledged before
# the backup started must be in the backup (a plain cp lost 60 of them), the backup passes
# integrity_check and is mode 0600, and an existing file is only replaced with --force. Restore
# refuses a target a running server has open, a damaged backup and one newer than the binary,
# and puts a backup back so that a server starts on it with exactly its data.
source "$(dirname "$0")/lib.sh" "$1"
command -v sqlite3 >/dev/null || { echo "sqlite3 (CLI) is required" >&2; exit 2; }

mode_of() { stat -c %a "$1"; }

# --- help ---------------------------------------------------------------------------------------
"$SAFETUNE" backup --help | grep -q -- '--out' || fail "backup --help does not name --out"
ok
"$SAFETUNE" restore --help | grep -q -- '--from' || fail "restore --help does not name --from"
ok
"$SAFETUNE" --help | grep -q 'backup' || fail "--help does not list backup"
ok
set +e
"$SAFETUNE" backup --db "$DB" >/dev/null 2>&1
rc=$?
set -e
expect_eq "$rc" 2 "backup without --out"

# --- a backup while a writer is busy ------------------------------------------------------------
start_server
S="$(create_session rat-backup)"
OBS='{"setting":{"amplitude":0.5},"outcome":{"ds":0.3},"status":"completed"}'
ACKED="$WORK/acked"
: >"$ACKED"
writer() {
  local i code
  for ((i = 1; i <= 3000; i++)); do
    [[ -e "$WORK/stop" ]] && break
    code="$(curl -sS -o /dev/null -w '%{http_code}' --max-time 20 -H "Authorization: Bearer $TOKEN" \
      -H 'Content-Type: application/json' -H "Idempotency-Key: k-$i" --data-binary "$OBS" \
      "$BASE/v1/sessions/$S/observations" 2>/dev/null || true)"
    [[ "$code" == 201 ]] && echo "k-$i" >>"$ACKED"
  done
}
writer &
writer_pid=$!
ALL_PIDS+=("$writer_pid")
# Bounded wait for some acknowledged writes.
for ((i = 0; i < 300; i++)); do
  [[ $(wc -l <"$ACKED") -ge 40 ]] && break
  sleep 0.05
done
[[ $(wc -l <"$ACKED") -ge 40 ]] || fail "the writer got fewer than 40 acknowledgements in 15 s"
cp "$ACKED" "$WORK/acked.before"   # all of these were acknowledged before the backup started
"$SAFETUNE" backup --db "$DB" --out "$WORK/backup.db" >"$WORK/backup.out" 2>&1 ||
  fail "backup while writing: $(cat "$WORK/backup.out")"
ok
before_done="$(wc -l <"$ACKED")"
# The writer kept going during the backup and goes on after it.
for ((i = 0; i < 300; i++)); do
  [[ $(wc -l <"$ACKED") -ge $((before_done + 20)) ]] && break
  sleep 0.05
done
touch "$WORK/stop"
wait "$writer_pid"
total="$(wc -l <"$ACKED")"
[[ $total -ge $((before_done + 20)) ]] || fail "the writer stalled after the backup ($total acknowledged)"
ok
grep -q 'integrity ok' "$WORK/backup.out" || fail "backup did not report its verification: $(cat "$WORK/backup.out")"
ok
expect_eq "$(mode_of "$WORK/backup.db")" 600 "backup file mode"
expect_eq "$(sqlite3 "$WORK/backup.db" 'PRAGMA integrity_check')" ok "backup integrity"
sqlite3 "$WORK/backup.db" "SELECT idempotency_key FROM observations WHERE session_id = '$S'" |
  sort >"$WORK/in-backup"
sort "$WORK/acked.before" >"$WORK/acked.before.sorted"
missing="$(comm -23 "$WORK/acked.before.sorted" "$WORK/in-backup" | wc -l)"
expect_eq "$missing" 0 "acknowledged-before-backup observations missing from the backup"
in_backup="$(wc -l <"$WORK/in-backup")"
[[ $in_backup -ge $(wc -l <"$WORK/acked.before") && $in_backup -le $total ]] ||
  fail "backup holds $in_backup observations; acknowledged before: $(wc -l <"$WORK/acked.before"), in all: $total"
ok
echo "info: $(wc -l <"$WORK/acked.before") acknowledged before the backup, $in_backup in it, $total in all" >&2
# The copy is one commit's database: its session counter matches its rows.
expect_eq "$(sqlite3 "$WORK/backup.db" "SELECT observation_count FROM sessions WHERE id = '$S'")" \
  "$in_backup" "session observation_count in the backup"
[[ ! -e "$WORK/backup.db-wal" ]] || fail "the backup is not self-contained (a -wal beside it)"
ok
[[ -z "$(find "$WORK" -maxdepth 1 -name '.backup.db.*')" ]] || fail "a temporary file was left behind"
ok

# An existing file is replaced only with --force.
sum_before="$(sha256sum <"$WORK/backup.db")"
set +e
"$SAFETUNE" backup --db "$DB" --out "$WORK/backup.db" >"$WORK/again.out" 2>&1
rc=$?
set -e
[[ $rc -ne 0 ]] || fail "backup replaced an existing file without --force"
ok
grep -q -- '--force' "$WORK/again.out" || fail "the refusal does not mention --force: $(cat "$WORK/again.out")"
ok
expect_eq "$(sha256sum <"$WORK/backup.db")" "$sum_before" "the existing backup is untouched"
"$SAFETUNE" backup --db "$DB" --out "$WORK/backup.db" --force >/dev/null 2>&1 || fail "backup --force"
ok
expect_eq "$(sqlite3 "$WORK/backup.db" "SELECT count(*) FROM observations")" "$total" "backup --force is current"

# --- restore --------------------------------------------------------------------------------------
# Not while a server has the target open: refused, and the server keeps working.
set +e
"$SAFETUNE" restore --from "$WORK/backup.db" --db "$DB" --force >"$WORK/r1.out" 2>&1
rc=$?
set -e
[[ $rc -ne 0 ]] || fail "restore replaced a database a running server has open"
ok
grep -q 'in use' "$WORK/r1.out" || fail "the refusal does not say the database is in use: $(cat "$WORK/r1.out")"
ok
req POST "/v1/sessions/$S/observations" "$OBS" -H 'Idempotency-Key: after-refusal'
expect_status 201
stop_server
expect_eq "$EXIT_CODE" 0 "serve exit code"

# Into a new file.
"$SAFETUNE" restore --from "$WORK/backup.db" --db "$WORK/restored.db" >"$WORK/r2.out" 2>&1 ||
  fail "restore into a new file: $(cat "$WORK/r2.out")"
ok
expect_eq "$(mode_of "$WORK/restored.db")" 600 "restored file mode"
expect_eq "$(sqlite3 "$WORK/restored.db" "SELECT count(*) FROM observations")" "$total" "restored observations"
set +e
"$SAFETUNE" restore --from "$WORK/backup.db" --db "$WORK/restored.db" >"$WORK/r3.out" 2>&1
rc=$?
set -e
[[ $rc -ne 0 ]] || fail "restore replaced an existing database without --force"
ok

# A damaged backup and a newer one are refused; the target is untouched.
head -c 16384 /dev/urandom >"$WORK/garbage.db"
sqlite3 "$WORK/newer.db" 'CREATE TABLE t(x); PRAGMA user_version = 999;'
for bad in garbage newer; do
  set +e
  "$SAFETUNE" restore --from "$WORK/$bad.db" --db "$DB" --force >"$WORK/bad.out" 2>&1
  rc=$?
  set -e
  [[ $rc -ne 0 ]] || fail "restore accepted the $bad backup"
  ok
done
grep -q 'newer' "$WORK/bad.out" || fail "the newer backup's refusal does not say newer: $(cat "$WORK/bad.out")"
ok
expect_eq "$(sqlite3 "$DB" "SELECT count(*) FROM observations")" "$((total + 1))" "target untouched by refused restores"

# Over the stopped server's database: the server comes back with exactly the backup's data.
"$SAFETUNE" restore --from "$WORK/backup.db" --db "$DB" --force >"$WORK/r4.out" 2>&1 ||
  fail "restore --force over the database: $(cat "$WORK/r4.out")"
ok
expect_eq "$(mode_of "$DB")" 600 "restored database mode"
start_server
req GET "/v1/sessions/$S"
expect_status 200
expect_json .observation_count "$total"
req POST "/v1/sessions/$S/observations" "$OBS" -H 'Idempotency-Key: after-restore'
expect_status 201
expect_json .seq "$((total + 1))"
stop_server
expect_eq "$(sqlite3 "$DB" 'PRAGMA integrity_check')" ok "integrity after restore"
expect_eq "$(sqlite3 "$DB" "SELECT count(*) FROM observations WHERE idempotency_key = 'after-refusal'")" 0 \
  "the restore replaced what came after the backup"
finish
