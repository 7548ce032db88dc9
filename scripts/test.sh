#!/usr/bin/env bash
# Installs what is missing, builds, and runs every test: the normal build (warnings are
# errors), then again under AddressSanitizer + UndefinedBehaviorSanitizer.
#   scripts/test.sh            everything except tests labelled `slow`; sanitized: the tests
#                              that run no libtorch (under the sanitizers the others are
#                              labelled `slow`: libtorch runs many times slower there)
#   scripts/test.sh --slow     only the `slow` tests: the normal build's, then the whole
#                              sanitizer build and its `slow` tests (together with the default
#                              run, the whole suite under the sanitizers)
#   scripts/test.sh --no-sanitize   skip the sanitizer build
#   scripts/test.sh --no-fuzz       skip the fuzz step (scripts/fuzz.sh, a few seconds per
#                                   libFuzzer target, build-fuzz/ with clang)
#   scripts/test.sh --no-package    skip the package step (scripts/package.sh test: the Debian
#                                   packages built in build-deb/, lintian, then installed into a
#                                   clean Debian 12 root and run there; about 3 min)
#   scripts/test.sh --arm64         add the arm64 step (scripts/cross-arm64.sh: the cross build
#                                   in build-arm64/ and its tests under qemu, 15 min from
#                                   nothing, 13 with its sysroot cached; then the arm64
#                                   packages, scripts/package.sh test --arm64, 2.5 min)
set -euo pipefail
cd "$(dirname "$0")/.."

slow=0
sanitize=1
fuzz=1
package=1
arm64=0
for a in "$@"; do
  case "$a" in
    --slow) slow=1 ;;
    --no-sanitize) sanitize=0 ;;
    --no-fuzz) fuzz=0 ;;
    --no-package) package=0 ;;
    --arm64) arm64=1 ;;
    *) echo "test.sh: unknown option '$a' (known: --slow, --no-sanitize, --no-fuzz, --no-package, --arm64)" >&2; exit 2 ;;
  esac
done

scripts/setup.sh
jobs=$(nproc)
filter=(-LE slow)
[ $slow -eq 1 ] && filter=(-L slow)

run_suite() {  # build-dir, build target, extra cmake args...
  local dir=$1 target=$2; shift 2
  # A test binary that was not built (quick_tests leaves out the libtorch ones, all `slow`
  # there) stands in ctest as one TARGET_NOT_BUILT test: skip those.
  local skip=()
  [ "$target" != all ] && skip=(-E '_NOT_BUILT$')
  echo "== configure $dir $* ($(( $(date +%s) - start )) s)"
  cmake -S . -B "$dir" -G Ninja -DMT_WERROR=ON "$@" >/dev/null
  echo "== build $dir $target ($(( $(date +%s) - start )) s)"
  cmake --build "$dir" -j "$jobs" --target "$target"
  echo "== test $dir ($(( $(date +%s) - start )) s)"
  (cd "$dir" && ctest --output-on-failure -j "$jobs" "${filter[@]}" "${skip[@]}" --timeout 300)
}

start=$(date +%s)
run_suite build all
# training/ (Python, Debian's torch at /usr/bin/python3; its mel test links build/lib).
echo "== pytest training/tests"
pytest_filter="not slow"
[ $slow -eq 1 ] && pytest_filter="slow"
# Exit status 5 is "no test selected" (e.g. --slow when none is slow).
/usr/bin/python3 -m pytest -q -m "$pytest_filter" training/tests || [ $? -eq 5 ]
if [ $sanitize -eq 1 ]; then
  export ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1
  target=quick_tests
  [ $slow -eq 1 ] && target=all
  run_suite build-asan $target -DMT_SANITIZE=address,undefined -DCMAKE_BUILD_TYPE=Debug
fi
if [ $fuzz -eq 1 ] && [ $slow -eq 0 ]; then
  echo "== fuzz ($(( $(date +%s) - start )) s)"
  scripts/fuzz.sh 5
fi
if [ $package -eq 1 ] && [ $slow -eq 0 ]; then
  echo "== packages ($(( $(date +%s) - start )) s)"
  if [ "$(id -u)" -eq 0 ]; then
    scripts/package.sh test
  else
    echo "packages: not root, so built and checked only (the install test needs chroot)"
    scripts/package.sh build
  fi
fi
if [ $arm64 -eq 1 ] && [ $slow -eq 0 ]; then
  echo "== arm64 ($(( $(date +%s) - start )) s)"
  scripts/cross-arm64.sh test
  scripts/package.sh test --arm64
fi
echo "== all tests passed in $(( $(date +%s) - start )) s"
