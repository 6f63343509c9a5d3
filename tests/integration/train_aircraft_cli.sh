#!/usr/bin/env bash
# `safetune train --model-type aircraft` from the command line, a few seconds: a two-episode run
# with ridge members writes a versioned aircraft_acquisition artifact with its metadata and a
# checkpoint; `bench aircraft` runs meta only when DIR/aircraft/acquisition.json exists ("meta:
# absent" otherwise, never a substitute); bad flags exit 2.
source "$(dirname "$0")/lib.sh" "$1"

MODELS="$WORK/models"
mkdir -p "$MODELS/aircraft"
"$SAFETUNE" train --model-type aircraft --out "$MODELS/aircraft/acquisition.json" --episodes 2 \
  --decisions 2 --held-out 30 --candidates 4 --members linear --validate-every 2 \
  --validation-damages 1 --checkpoint-dir "$WORK/ckpt" --checkpoint-every 2 --quiet \
  >"$WORK/train.out" 2>"$WORK/train.err" || fail "train exited $?: $(cat "$WORK/train.err")"
ok
A="$MODELS/aircraft/acquisition.json"
expect_eq "$(jq -r .kind "$A")" aircraft_acquisition "artifact kind"
expect_eq "$(jq .format_version "$A")" 1 "format_version"
expect_eq "$(jq .metadata.episodes "$A")" 2 "episodes in the metadata"
expect_eq "$(jq .metadata.training_distribution.nasa_cases_seen "$A")" false "no NASA case in training"
expect_eq "$(jq '.metadata.validation | length' "$A")" 1 "one validation"
expect_eq "$(jq .network.architecture.query_size "$A")" 8 "Q over U = 2 actions x 4 controls"
[[ -s "$WORK/ckpt/aircraft_acquisition.ckpt" ]] || fail "no checkpoint"
ok

bench() {
  "$SAFETUNE" bench aircraft --models "$1" --held-out synthetic 1 --trials 1 --decisions 1 \
    --policies "$2" --held-out-transitions 20 --members linear --json
}
# With the artifact: meta runs.
bench "$MODELS" meta >"$WORK/with.json" 2>"$WORK/with.err" || fail "bench with meta exited $?: $(cat "$WORK/with.err")"
ok
expect_eq "$(jq -r .meta "$WORK/with.json")" present "meta present"
expect_eq "$(jq '.policies.meta.trials' "$WORK/with.json")" 1 "meta trials"
# Without it: meta is absent, and asking for it is refused.
mkdir -p "$WORK/empty/aircraft"
bench "$WORK/empty" random >"$WORK/without.json" 2>/dev/null || fail "bench without meta exited $?"
ok
expect_eq "$(jq -r .meta "$WORK/without.json")" "absent: no trained aircraft acquisition network" "meta absent"
expect_eq "$(jq '.policies | has("meta")' "$WORK/without.json")" false "no meta row"
set +e
bench "$WORK/empty" meta >/dev/null 2>"$WORK/refused.err"
rc_meta=$?
"$SAFETUNE" train --model-type aircraft --out "$WORK/x.json" --episodes 0 >/dev/null 2>"$WORK/bad.err"
rc_bad=$?
echo '{"kind": "admets_acquisition", "format_version": 1}' >"$WORK/empty/aircraft/acquisition.json"
bench "$WORK/empty" random >/dev/null 2>"$WORK/foreign.err"
rc_foreign=$?
set -e
expect_eq "$rc_meta" 2 "meta without an artifact"
expect_eq "$rc_bad" 2 "--episodes 0"
expect_eq "$rc_foreign" 2 "a foreign artifact"
grep -q "aircraft_acquisition" "$WORK/foreign.err" || fail "message: $(cat "$WORK/foreign.err")"
ok
finish
