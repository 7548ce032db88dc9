#!/usr/bin/env bash
# Runs every libFuzzer target of tests/fuzz/ (one per parser) for SECONDS each (default 20), one
# after the other, on a copy of its seed corpus (tests/fuzz/corpus/NAME/), and prints the
# executions of each. Fails (exit 1) on any crash, sanitizer report, leak or timeout; the input
# that did it is kept in build-fuzz/fuzz-artifacts/. Configures and builds build-fuzz/ with clang
# when needed (-DMT_FUZZ=ON: the libraries of the targets are compiled with clang there too).
#   scripts/fuzz.sh [SECONDS] [NAME...]       NAME: meta, config, obj, ... (default: all)
#   scripts/fuzz.sh --runs N [NAME...]        each target until N executions, however long
set -euo pipefail
cd "$(dirname "$0")/.."

runs=0
if [ "${1:-}" = --runs ]; then
  runs=${2:-}
  case "$runs" in
    '' | *[!0-9]*) echo "fuzz.sh: --runs needs a whole number, not '$runs'" >&2; exit 2 ;;
  esac
  shift 2
  seconds=0
else
  seconds=${1:-20}
  [ $# -gt 0 ] && shift
  case "$seconds" in
    '' | *[!0-9]*) echo "fuzz.sh: SECONDS must be a whole number, not '$seconds'" >&2; exit 2 ;;
  esac
fi
names=("$@")
if [ ${#names[@]} -eq 0 ]; then
  names=()
  for f in tests/fuzz/fuzz_*.cpp; do
    n=$(basename "$f" .cpp); n=${n#fuzz_}
    [ -d "tests/fuzz/corpus/$n" ] && names+=("$n")  # helpers (fuzz_util, stubs) have none
  done
fi
command -v clang++ >/dev/null || { echo "fuzz.sh: clang++ not found (scripts/setup.sh installs it)" >&2; exit 1; }

dir=build-fuzz
start=$(date +%s)
if [ ! -f "$dir/build.ninja" ]; then
  CC=clang CXX=clang++ cmake -S . -B "$dir" -G Ninja -DMT_FUZZ=ON -DMT_BUILD_TESTS=OFF \
    -DCMAKE_BUILD_TYPE=RelWithDebInfo >/dev/null
fi
targets=()
for n in "${names[@]}"; do targets+=("fuzz_$n"); done
nice cmake --build "$dir" -j "$(nproc)" --target "${targets[@]}"
if [ "$runs" -gt 0 ]; then
  limit=(-runs="$runs") per="$runs executions per target"
else
  limit=(-max_total_time="$seconds") per="$seconds s per target"
fi
echo "== fuzz: built in $(( $(date +%s) - start )) s; $per"

export ASAN_OPTIONS=detect_leaks=1:abort_on_error=1:allocator_may_return_null=1
export UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1
work="$dir/fuzz-work"
artifacts="$dir/fuzz-artifacts"
mkdir -p "$artifacts"
failed=()
summary=()
for n in "${names[@]}"; do
  rm -rf "${work:?}/$n" && mkdir -p "$work/$n"
  cp -r "tests/fuzz/corpus/$n" "$work/$n/corpus"
  log="$work/$n/log"
  rc=0
  t0=$(date +%s)
  # -timeout: one input running longer than 10 s is a hang; -rss_limit_mb: more is a leak or
  # an unbounded allocation.
  nice "$dir/fuzz/fuzz_$n" "${limit[@]}" -timeout=10 -rss_limit_mb=2048 \
    -print_final_stats=1 -artifact_prefix="$artifacts/$n-" "$work/$n/corpus" >"$log" 2>&1 || rc=$?
  execs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -1)
  line=$(printf '%-12s %10s executions in %s s' "$n" "${execs:-?}" "$(( $(date +%s) - t0 ))")
  if [ $rc -ne 0 ]; then
    line="$line  FAILED (exit $rc), log: $log"
    failed+=("$n")
    grep -E '^==[0-9]+==ERROR|SUMMARY|runtime error|Test unit written|ALARM|timeout|out-of-memory' "$log" | head -8 >&2 || true
  fi
  echo "$line"
  summary+=("$line")
done
echo "== fuzz: $(( $(date +%s) - start )) s in all"
printf '%s\n' "${summary[@]}"
if [ ${#failed[@]} -gt 0 ]; then
  echo "fuzz.sh: findings in: ${failed[*]} (inputs in $artifacts/)" >&2
  exit 1
fi
