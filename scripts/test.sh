#!/usr/bin/env bash
# Installs what is missing, builds, and runs every test: the normal build (warnings are
# errors), then the same suite under AddressSanitizer + UndefinedBehaviorSanitizer.
#   scripts/test.sh            everything except tests labelled `slow`
#   scripts/test.sh --slow     only the `slow` tests
#   scripts/test.sh --no-sanitize   skip the sanitizer build
set -euo pipefail
cd "$(dirname "$0")/.."

slow=0
sanitize=1
for a in "$@"; do
  case "$a" in
    --slow) slow=1 ;;
    --no-sanitize) sanitize=0 ;;
    *) echo "test.sh: unknown option '$a' (known: --slow, --no-sanitize)" >&2; exit 2 ;;
  esac
done

scripts/setup.sh
jobs=$(nproc)
filter=(-LE slow)
[ $slow -eq 1 ] && filter=(-L slow)

run_suite() {  # build-dir, extra cmake args...
  local dir=$1; shift
  echo "== configure $dir $* ($(( $(date +%s) - start )) s)"
  cmake -S . -B "$dir" -G Ninja -DMT_WERROR=ON "$@" >/dev/null
  echo "== build $dir ($(( $(date +%s) - start )) s)"
  cmake --build "$dir" -j "$jobs"
  echo "== test $dir ($(( $(date +%s) - start )) s)"
  (cd "$dir" && ctest --output-on-failure -j "$jobs" "${filter[@]}" --timeout 300)
}

start=$(date +%s)
run_suite build
# training/ (Python, Debian's torch at /usr/bin/python3; its mel test links build/lib).
echo "== pytest training/tests"
pytest_filter="not slow"
[ $slow -eq 1 ] && pytest_filter="slow"
# Exit status 5 is "no test selected" (e.g. --slow when none is slow).
/usr/bin/python3 -m pytest -q -m "$pytest_filter" training/tests || [ $? -eq 5 ]
if [ $sanitize -eq 1 ]; then
  export ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1
  run_suite build-asan -DMT_SANITIZE=address,undefined -DCMAKE_BUILD_TYPE=Debug
fi
echo "== all tests passed in $(( $(date +%s) - start )) s"
