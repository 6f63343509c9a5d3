#!/usr/bin/env bash
# Bounded fuzzing smoke run of every libFuzzer harness (CI; not a ctest test).
#
#   cmake --preset fuzz && cmake --build --preset fuzz -j2 && tests/fuzz/smoke.sh build/fuzz
#   tests/fuzz/smoke.sh build/fuzz 600 fuzz_api_handle      # 10 min, one harness
#
# Arguments: BUILD_DIR [SECONDS_PER_HARNESS (default 60)] [HARNESS ...] (default: all four).
# Each harness starts from a temporary copy of its seed corpus (tests/fuzz/corpus/<harness>/, so
# the tree stays clean) with its dictionary if it has one, under ASan + UBSan with
# -rss_limit_mb=2048 -timeout=10. Any crash, leak, timeout or OOM fails the run (exit 1); the
# reproducer is kept under BUILD_DIR/fuzz-artifacts/<date-time>/<harness>/ and its path and bytes
# (hex) are printed. Reproduce with
#   LSAN_OPTIONS=suppressions=tests/fuzz/lsan.supp BUILD_DIR/<harness> <reproducer>
# The last line is "fuzz: N passed, M failed" (one harness is one test). Each harness's libFuzzer
# log is kept as BUILD_DIR/fuzz-logs/<date-time>/<harness>.log. FUZZ_FLAGS adds libFuzzer flags
# (the long runs of docs/performance/fuzzing.md use FUZZ_FLAGS=-runs=10000000).
set -uo pipefail

if [[ $# -lt 1 || ! -d "$1" ]]; then
  echo "usage: $0 BUILD_DIR [SECONDS_PER_HARNESS] [HARNESS ...]" >&2
  exit 2
fi
build="$(cd "$1" && pwd)"
seconds="${2:-60}"
shift $(( $# >= 2 ? 2 : 1 ))
harnesses=("$@")
if (( ${#harnesses[@]} == 0 )); then
  harnesses=(fuzz_api_handle fuzz_json_validation fuzz_dataset_csv fuzz_page_token)
fi
here="$(cd "$(dirname "$0")" && pwd)"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT

export ASAN_OPTIONS="${ASAN_OPTIONS:-detect_leaks=1:allocator_may_return_null=0}"
export LSAN_OPTIONS="${LSAN_OPTIONS:-suppressions=$here/lsan.supp:print_suppressions=0}"
export UBSAN_OPTIONS="${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}"

run_id="$(date +%Y%m%d-%H%M%S)"
failed=()
for h in "${harnesses[@]}"; do
  bin="$build/$h"
  if [[ ! -x "$bin" ]]; then
    echo "fuzz smoke: $bin is missing (build it with: cmake --build --preset fuzz)" >&2
    failed+=("$h (not built)")
    continue
  fi
  corpus="$work/corpus/$h"
  artifacts="$build/fuzz-artifacts/$run_id/$h"
  mkdir -p "$corpus" "$artifacts"
  cp "$here/corpus/$h/"* "$corpus/"
  dict=()
  [[ -f "$here/$h.dict" ]] && dict=(-dict="$here/$h.dict")
  log="$build/fuzz-logs/$run_id/$h.log"
  mkdir -p "$(dirname "$log")"
  echo "fuzz smoke: $h for ${seconds} s ($(ls "$corpus" | wc -l) seeds)"
  start=$(date +%s)
  "$bin" "$corpus" "${dict[@]}" -max_total_time="$seconds" -rss_limit_mb=2048 -timeout=10 \
    -artifact_prefix="$artifacts/" -print_final_stats=1 ${FUZZ_FLAGS:-} >"$log" 2>&1
  rc=$?
  wall=$(( $(date +%s) - start ))
  # The last status line: "#N DONE cov: C ft: F corp: ... exec/s: E rss: R".
  status_line="$(grep -E '^#[0-9]+' "$log" | tail -1)"
  execs="$(sed -n 's/^stat::number_of_executed_units: *//p' "$log")"
  echo "fuzz smoke: $h rc=$rc wall=${wall}s executions=${execs:-?} | ${status_line}"
  reproducers=("$artifacts"/crash-* "$artifacts"/leak-* "$artifacts"/timeout-* "$artifacts"/oom-*)
  found=()
  for f in "${reproducers[@]}"; do [[ -e "$f" ]] && found+=("$f"); done
  if (( rc != 0 || ${#found[@]} > 0 )); then
    echo "fuzz smoke: $h FAILED; the end of its log:" >&2
    tail -60 "$log" >&2
    for f in "${found[@]}"; do
      echo "fuzz smoke: reproducer $f ($(stat -c %s "$f") bytes), reproduce with: $bin $f" >&2
      od -An -tx1 -v "$f" | head -40 >&2
    done
    failed+=("$h")
  fi
done

rmdir "$build/fuzz-artifacts/$run_id"/* "$build/fuzz-artifacts/$run_id" 2>/dev/null
if (( ${#failed[@]} > 0 )); then
  echo "fuzz smoke: FAILED: ${failed[*]}" >&2
  echo "fuzz: $(( ${#harnesses[@]} - ${#failed[@]} )) passed, ${#failed[@]} failed"
  exit 1
fi
echo "fuzz smoke: ${#harnesses[@]} harnesses, ${seconds} s each, no crash, leak, timeout or OOM"
echo "fuzz: ${#harnesses[@]} passed, 0 failed"
