#!/usr/bin/env bash
# MPI fan-out (issue 18 item 4): `mpirun -np 2 safetune train|bench ...` gives the artifact and the
# bench JSON of the one-process run for the same seed, bit for bit, once the timing fields are
# removed (training_seconds, every *seconds* / *_ms* / cpu / wall / elapsed field, the machine's
# load and rusage, and `workers`, the per-rank thread count). Rank 0 alone writes and prints.
# Skips (77) when mpirun is absent or the binary was built without MPI (SAFETUNE_HAVE_MPI=0 from
# CMake). Small on purpose: well under a minute on the loaded 2-core machine.
source "$(dirname "$0")/lib.sh" "$1"

command -v mpirun >/dev/null || skip "mpirun is absent (apt-get install openmpi-bin libopenmpi-dev)"
[[ "${SAFETUNE_HAVE_MPI:-1}" == 1 ]] || skip "this safetune was built without MPI (SAFETUNE_MPI)"
# As root OpenMPI wants both variables; --oversubscribe in case the machine reports one slot;
# shared memory only (no network), and no core binding (other processes share the cores).
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
MPI=(mpirun -np 2 --oversubscribe --bind-to none --mca btl self,vader)

# jq: the document without its timing and run-layout fields.
STRIP='walk(if type == "object" then with_entries(select(.key | test("seconds|_ms|cpu|wall|elapsed|^machine$|^command$|^workers$") | not)) else . end)'
same() {  # same A B WHAT
  local a b
  a="$(jq -S "$STRIP" "$1")" || fail "$3: $1 is not JSON"
  b="$(jq -S "$STRIP" "$2")" || fail "$3: $2 is not JSON"
  [[ -n "$a" && "$a" != null ]] || fail "$3: empty document"
  [[ "$a" == "$b" ]] || { diff <(echo "$a") <(echo "$b") | head -20 >&2; fail "$3 differs between 1 process and 2 ranks"; }
  ok
}

# ADMETS: 24 episodes (3 rounds of 8; DQN updates start in the third), 4 validation rats.
ADMETS=(train --model-type admets --episodes 24 --validate-every 8 --validation-rats 4 --seed 3
  --workers 1 --quiet)
"$SAFETUNE" "${ADMETS[@]}" --out "$WORK/admets1.json" 2>"$WORK/a1.err" || fail "train admets: $(cat "$WORK/a1.err")"
"${MPI[@]}" "$SAFETUNE" "${ADMETS[@]}" --out "$WORK/admets2.json" --checkpoint-dir "$WORK/ckpt" \
  --checkpoint-every 8 >"$WORK/a2.out" 2>"$WORK/a2.err" || fail "mpirun train admets: $(cat "$WORK/a2.err")"
grep -q "training on 2 MPI ranks" "$WORK/a2.err" || fail "rank 0 did not say it trains on 2 ranks: $(cat "$WORK/a2.err")"
[[ "$(grep -c '^wrote ' "$WORK/a2.err")" == 1 ]] || fail "not exactly one rank reported: $(cat "$WORK/a2.err")"
[[ -s "$WORK/ckpt/admets_acquisition.ckpt" ]] || fail "no checkpoint from rank 0"
[[ "$(jq .metadata.updates "$WORK/admets1.json")" -gt 0 ]] || fail "no DQN update: the test would not cover them"
ok
same "$WORK/admets1.json" "$WORK/admets2.json" "the ADMETS artifact"

# Aircraft: 12 episodes of 4 decisions with ridge members, 2 validation damages.
AIRCRAFT=(train --model-type aircraft --episodes 12 --validate-every 6 --validation-damages 2
  --decisions 4 --held-out 20 --candidates 4 --members linear --seed 3 --workers 1 --quiet)
"$SAFETUNE" "${AIRCRAFT[@]}" --out "$WORK/aircraft1.json" 2>"$WORK/c1.err" || fail "train aircraft: $(cat "$WORK/c1.err")"
"${MPI[@]}" "$SAFETUNE" "${AIRCRAFT[@]}" --out "$WORK/aircraft2.json" 2>"$WORK/c2.err" || fail "mpirun train aircraft: $(cat "$WORK/c2.err")"
[[ "$(jq .metadata.updates "$WORK/aircraft1.json")" -gt 0 ]] || fail "no aircraft DQN update"
ok
same "$WORK/aircraft1.json" "$WORK/aircraft2.json" "the aircraft artifact"

# bench admets on 3 synthetic rats (jobs fanned out), bench aircraft on 2 synthetic damages.
BA=(bench admets --synthetic 3 --trials 2 --steps 4 --policies bao,random,safeopt --lambda-sweep 1
  --no-unconstrained --workers 1 --json)
"$SAFETUNE" "${BA[@]}" >"$WORK/ba1.json" 2>"$WORK/ba1.err" || fail "bench admets: $(cat "$WORK/ba1.err")"
"${MPI[@]}" "$SAFETUNE" "${BA[@]}" >"$WORK/ba2.json" 2>"$WORK/ba2.err" || fail "mpirun bench admets: $(cat "$WORK/ba2.err")"
[[ "$(jq -c . "$WORK/ba2.json" | wc -l)" == 1 ]] || fail "more than one rank printed the bench"
ok
same "$WORK/ba1.json" "$WORK/ba2.json" "the ADMETS bench"
BC=(bench aircraft --models "$WORK/none" --held-out synthetic 2 --trials 1 --decisions 2
  --policies random,uncertainty --held-out-transitions 20 --members linear --json)
mkdir -p "$WORK/none/aircraft"
"$SAFETUNE" "${BC[@]}" >"$WORK/bc1.json" 2>"$WORK/bc1.err" || fail "bench aircraft: $(cat "$WORK/bc1.err")"
"${MPI[@]}" "$SAFETUNE" "${BC[@]}" >"$WORK/bc2.json" 2>"$WORK/bc2.err" || fail "mpirun bench aircraft: $(cat "$WORK/bc2.err")"
ok
same "$WORK/bc1.json" "$WORK/bc2.json" "the aircraft bench"
finish
