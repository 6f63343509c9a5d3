#!/usr/bin/env bash
# `safetune bench admets` from the command line: held-out synthetic rats (--synthetic) run with a
# seed per rat (AdmetsBenchOptions::seed_per_subject, unit-tested in admets_bench_test) and write
# bench.json plus the figures; --dataset and --synthetic exclude each
# other; a run on the six rat twins names them (skipped, exit 77, when the shared dataset is
# absent). Small runs only (a few seconds).
source "$(dirname "$0")/lib.sh" "$1"

SHARED_DATA="$(shared_data_path data/rats/amplitude_ds_6rats.csv)"

OUT="$WORK/synthetic"
"$SAFETUNE" bench admets --synthetic 3 --synthetic-seed 5 --trials 2 --steps 3 \
  --policies bao,random --lambda-sweep "" --no-unconstrained --json --out "$OUT" \
  >"$WORK/synthetic.json" 2>"$WORK/synthetic.err" || fail "bench --synthetic exited $?"
ok
J="$WORK/synthetic.json"
expect_eq "$(jq -c .subjects "$J")" '["synthetic-0","synthetic-1","synthetic-2"]' "subjects"
expect_eq "$(jq .options.seed_per_subject "$J")" true "seed_per_subject"
expect_eq "$(jq '.policies.bao.trials' "$J")" 6 "bao trials (3 rats x 2)"
expect_eq "$(jq -r '.policies.random.status' "$J")" ok "random status"
expect_eq "$(jq '.policies.bao.per_subject | length' "$J")" 3 "per-rat results"
for f in bench.json fig3b_info_gain_bars.svg safety_tradeoff.svg; do
  [[ -s "$OUT/$f" ]] || fail "missing $OUT/$f"
  ok
done
expect_eq "$(jq -c .subjects "$OUT/bench.json")" '["synthetic-0","synthetic-1","synthetic-2"]' \
  "bench.json in --out"

# Exactly one source of subjects.
set +e
"$SAFETUNE" bench admets --synthetic 3 --dataset "$SHARED_DATA" >/dev/null 2>"$WORK/both.err"
rc=$?
"$SAFETUNE" bench admets >/dev/null 2>"$WORK/none.err"
rc_none=$?
"$SAFETUNE" bench admets --synthetic 0 >/dev/null 2>"$WORK/zero.err"
rc_zero=$?
set -e
expect_eq "$rc" 2 "--dataset with --synthetic"
grep -q "exactly one of --dataset FILE and --synthetic N" "$WORK/both.err" || fail "message: $(cat "$WORK/both.err")"
ok
expect_eq "$rc_none" 2 "neither --dataset nor --synthetic"
expect_eq "$rc_zero" 2 "--synthetic 0"

# The twins: one of the six rats, shared seeds (the paper's protocol). Needs the shared data.
[[ -f "$SHARED_DATA" ]] || skip "shared data absent: $SHARED_DATA (set SAFETUNE_SHARED_DIR)"
"$SAFETUNE" bench admets --dataset "$SHARED_DATA" --subjects ARN052 --trials 1 --steps 2 \
  --policies bao --lambda-sweep "" --no-unconstrained --json >"$WORK/twin.json" 2>/dev/null \
  || fail "bench --dataset exited $?"
ok
expect_eq "$(jq -c .subjects "$WORK/twin.json")" '["ARN052"]' "twin subjects"
expect_eq "$(jq .options.seed_per_subject "$WORK/twin.json")" false "twins share seeds"
finish
