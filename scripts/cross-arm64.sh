#!/usr/bin/env bash
# Cross-builds meshtalk-edge for arm64 (the headsets) and runs its tests under qemu (issue 19).
#
#   scripts/cross-arm64.sh sysroot   make (or reuse) the arm64 sysroot and print its path
#   scripts/cross-arm64.sh build     ... and configure and build build-arm64/
#   scripts/cross-arm64.sh test      ... and run its tests under qemu (those left out: below)
#   scripts/cross-arm64.sh count [SECONDS]
#                                    instructions per frame of the shipped model's int8 products
#                                    on each arm64 kernel, counted by qemu (builds meshtalk-lab)
#
# Multiarch cannot hold arm64 libtorch beside amd64's, so the arm64 libraries live in a sysroot
# of their own: the -dev packages scripts/setup.sh names (so the two lists cannot drift), plus
# the C and C++ runtimes' headers, extracted by mmdebstrap from this machine's own package
# sources. It is cached outside the tree ($MT_CROSS_CACHE, default ~/.cache/meshtalk-edge),
# named by a hash of its package list and recipe, so a changed list makes a new one. Host tools:
# crossbuild-essential-arm64 (the cross compiler), qemu-user (qemu-aarch64), mmdebstrap.
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD
STEP=${1:-test}
case "$STEP" in sysroot | build | test | count) ;; *)
  echo "usage: scripts/cross-arm64.sh [sysroot|build|test|count [SECONDS]]" >&2
  exit 2
  ;;
esac

# ---- host tools --------------------------------------------------------------------------
scripts/install-missing.sh cross-arm64 crossbuild-essential-arm64 qemu-user mmdebstrap

# ---- the sysroot -------------------------------------------------------------------------
# setup.sh's -dev packages (the clang runtime is the host's fuzzing tool, not a library to link)
mapfile -t PACKAGES < <(grep -o '\b[a-z0-9.+-]*-dev\b' scripts/setup.sh | sort -u |
  grep -v '^libclang-rt')
# the runtimes, and the BLAS libtorch loads (setup.sh: without it the reference BLAS)
PACKAGES+=(libc6-dev libstdc++-12-dev libopenblas0-pthread)
LIST=$(printf '%s\n' "${PACKAGES[@]}" | sort -u)
# Named by the list and by how it is made (bump RECIPE when the steps below change).
RECIPE=2
HASH=$(printf '%s\nrecipe %s' "$LIST" "$RECIPE" | sha256sum | cut -c1-12)
CACHE=${MT_CROSS_CACHE:-$HOME/.cache/meshtalk-edge}
SYSROOT=$CACHE/sysroot-arm64-$HASH
if [ ! -f "$SYSROOT/.complete" ]; then
  SOURCES=/etc/apt/sources.list.d/debian.sources
  [ -f "$SOURCES" ] || SOURCES=/etc/apt/sources.list
  echo "cross-arm64: making the arm64 sysroot $SYSROOT (${#PACKAGES[@]} packages and their" \
    "dependencies; about 1 GB)"
  rm -rf "$SYSROOT.tmp"
  mkdir -p "$CACHE"
  start=$(date +%s)
  # The host's own package sources (a file given as the mirror is pasted into the sources).
  # The downloaded packages are kept for the database below (--skip=cleanup/apt/cache).
  mmdebstrap --quiet --arch=arm64 --variant=extract --skip=cleanup/apt/cache \
    --include="$(printf '%s,' "${PACKAGES[@]}" | sed 's/,$//')" \
    bookworm "$SYSROOT.tmp" "$SOURCES"
  # Extracting installs nothing, so dpkg's database is empty. dpkg-shlibdeps asks it which
  # package holds each library an arm64 binary needs (scripts/package.sh --arm64, with
  # DPKG_ADMINDIR set to it): record every package as installed, with its file list and its
  # shlibs and symbols files. The paths are the host's (the sysroot's prefix in front), as
  # dpkg-shlibdeps finds the libraries there.
  db=$SYSROOT.tmp/var/lib/dpkg
  : >"$db/status"
  echo 1 >"$db/info/format" # the multiarch layout: info/PACKAGE:ARCH.list for Multi-Arch: same
  ctl=$(mktemp -d)
  for deb in "$SYSROOT.tmp"/var/cache/apt/archives/*.deb; do
    name=$(dpkg-deb -f "$deb" Package)
    [ "$(dpkg-deb -f "$deb" Multi-Arch)" = same ] && name=$name:$(dpkg-deb -f "$deb" Architecture)
    { dpkg-deb -f "$deb" | sed '/^Package:/a Status: install ok installed'; echo; } >>"$db/status"
    dpkg-deb --fsys-tarfile "$deb" | tar -t | sed -e 's|^\.||' -e 's|/$||' -e '/^$/d' \
      -e "s|^|$SYSROOT|" >"$db/info/$name.list"
    rm -rf "${ctl:?}"/*
    dpkg-deb -e "$deb" "$ctl"
    for f in shlibs symbols; do
      if [ -f "$ctl/$f" ]; then cp "$ctl/$f" "$db/info/$name.$f"; fi
    done
  done
  rm -rf "$ctl" "$SYSROOT.tmp"/var/cache/apt/archives/*.deb
  # Absolute symlinks point into the host once the tree is a sysroot: make them relative.
  find "$SYSROOT.tmp" -type l -lname '/*' -print0 | while IFS= read -r -d '' link; do
    target=$(readlink "$link")
    ln -sfn "$(realpath -m --relative-to="$(dirname "$link")" "$SYSROOT.tmp$target")" "$link"
  done
  # update-alternatives and ldconfig never ran in an extracted tree: the BLAS and LAPACK
  # links the first makes, and OpenBLAS itself where the loader looks without ld.so.cache.
  lib=$SYSROOT.tmp/usr/lib/aarch64-linux-gnu
  for l in libblas.so.3 liblapack.so.3 libopenblas.so.0; do
    if [ ! -e "$lib/$l" ]; then
      found=$(find "$lib/openblas-pthread" -name "$l" | head -1)
      [ -n "$found" ] && ln -sfn "openblas-pthread/$(basename "$found")" "$lib/$l"
    fi
  done
  printf '%s\n' "$LIST" >"$SYSROOT.tmp/.packages"
  touch "$SYSROOT.tmp/.complete"
  mv "$SYSROOT.tmp" "$SYSROOT"
  # Sysroots of other lists or recipes are stale now (1.2 GB each).
  find "$CACHE" -mindepth 1 -maxdepth 1 -name 'sysroot-arm64-*' ! -name "$(basename "$SYSROOT")" \
    -exec rm -rf {} +
  echo "cross-arm64: sysroot made in $(($(date +%s) - start)) s"
fi
echo "cross-arm64: sysroot $SYSROOT"
[ "$STEP" = sysroot ] && exit 0

# ---- instructions per frame (count) ----------------------------------------------------------
# No arm64 hardware here, so the kernels' speed-up is estimated by the instructions they
# execute. Debian's qemu 7.2 has no plugins; its logs do: in_asm prints each translated block's
# instructions once, exec (with nochain, so that chained blocks are logged too) each execution
# of a block. Both only for the int8 products (dfilter: Int8Matrix::apply_quantized, into which
# the portable loop is inlined, and the gemv_* kernels it calls), added up by awk as they stream
# through a pipe, over `meshtalk-lab bench` of SECONDS of audio on the shipped model.
count_instructions() {  # seconds
  local lab=$BUILD/bin/meshtalk-lab work ranges
  work=$(mktemp -d)
  # Where qemu-aarch64 loads a PIE program (its `-d page` map), plus each function's offset.
  local addr size name
  ranges=""
  while read -r addr size _ name; do
    ranges+="${ranges:+,}$(printf '0x%x+0x%x' $((0x5500000000 + 0x$addr)) $((0x$size)))"
  done < <(aarch64-linux-gnu-nm -S --defined-only "$lab" |
    awk '$3 ~ /^[tT]$/ && $4 ~ /apply_quantized|gemv_(dotprod|i8mm)/')
  echo "instructions per frame in the int8 products, models/model_int8.mtd, qemu -cpu max:"
  local base=""
  for kernel in portable dotprod i8mm; do
    mkfifo "$work/log"
    awk '
      /^IN:/ { block = 1; pc = ""; n = 0; next }
      block && /^0x/ { if (pc == "") { pc = substr($1, 3, length($1) - 3); sub(/^0+/, "", pc) } n++; next }
      block { if (pc != "") size[pc] = n; block = 0 }
      /^Trace/ { split($4, f, "/"); p = f[2]; sub(/^0+/, "", p); total += size[p] }
      END { print total + 0 }' <"$work/log" >"$work/count" &
    QEMU_CPU=max MT_INT8_KERNEL=$kernel qemu-aarch64 -L "$SYSROOT" -d in_asm,exec,nochain \
      -dfilter "$ranges" -D "$work/log" "$lab" bench --model "$ROOT/models/model_int8.mtd" \
      --seconds "$1" --no-reference --json >"$work/bench.json"
    wait
    rm -f "$work/log"
    if ! grep -q "\"int8_kernel\":\"$kernel\"" "$work/bench.json"; then
      echo "cross-arm64: the bench did not run the $kernel kernel: $(cat "$work/bench.json")" >&2
      exit 1
    fi
    local frames total
    frames=$(grep -o '"frames":[0-9]*' "$work/bench.json" | cut -d: -f2)
    total=$(cat "$work/count")
    [ -z "$base" ] && base=$((total / frames))
    awk -v k="$kernel" -v t="$total" -v f="$frames" -v b="$base" 'BEGIN {
      printf "  %-9s %12d (%d frames", k, t / f, f
      if (k == "portable") print "; the baseline)"; else printf "; %.2fx fewer)\n", b / (t / f) }'
  done
  rm -rf "$work"
}

# ---- configure and build -----------------------------------------------------------------
BUILD=${MT_ARM64_BUILD:-build-arm64}
start=$(date +%s)
# A build made against another sysroot has its libraries' paths cached: start it afresh.
if [ -f "$BUILD/CMakeCache.txt" ] && ! grep -qx "MT_ARM64_SYSROOT:[A-Z]*=$SYSROOT" "$BUILD/CMakeCache.txt"; then
  echo "cross-arm64: $BUILD was made against another sysroot: removing it"
  rm -rf "$BUILD"
fi
cmake -S . -B "$BUILD" -G Ninja -DMT_WERROR=ON -DCMAKE_TOOLCHAIN_FILE="$ROOT/cmake/toolchain-aarch64.cmake" \
  -DMT_ARM64_SYSROOT="$SYSROOT" >/dev/null
if [ "$STEP" = count ]; then
  cmake --build "$BUILD" -j "$(nproc)" --target meshtalk-lab
  count_instructions "${2:-1}"
  exit 0
fi
cmake --build "$BUILD" -j "$(nproc)"
echo "cross-arm64: built $BUILD in $(($(date +%s) - start)) s"
[ "$STEP" = build ] && exit 0

# ---- tests under qemu ------------------------------------------------------------------------
# The test models are data, the same for both builds: the native build makes them
# (build-test-models/, which both builds' tests read).
if [ ! -f build-test-models/model_int8.mtd ]; then
  echo "cross-arm64: the test models are missing: make them with the native build first" \
    "(cmake --build build && (cd build && ctest -R '^make_test_models\$'))" >&2
  exit 1
fi
start=$(date +%s)
# Every test that is not `slow`, libtorch's included, but:
# - Speech.EveryTrainingVariant...: its fingerprint (pitch, zero crossings, duration) sees
#   espeak-ng's formant-only "max" variant differ by 0.0006 on arm64 against 0.006 on x86 (its
#   threshold is 0.002): the lab's synthetic voices, not the headset's.
# - the ALSA recovery tests, which read a PCM that runs on the wall clock with a 40 ms buffer:
#   an emulated reader falls behind it (one run of three lost 865 frames to an overrun).
# - the real-time goals (DaemonRealTime, DaemonSoak, and DaemonReadersIntegration's 30 +- 3 fps
#   over a few seconds, which an emulated daemon catching up misses): they measure the
#   emulator.
# - the lab's model commands run as programs (meshtalk-lab animate, eval, eval-real,
#   retarget, dub, model, quantcheck, bench; DaemonEval runs eval): each loads libtorch, 5 to
#   55 s a test under qemu, 10 min in all, and none of it runs on a headset. Their code is
#   tested in process above (runtime_test).
# - shm_install: a host-side script that runs the installed tool (scripts/package.sh --arm64
#   tests the arm64 install).
# The programs the others start (meshtalkd, meshtalk) run under qemu too: without
# binfmt_misc the host cannot exec an arm64 binary, so the tests prefix the emulator
# (MT_TEST_EMULATOR, tests/support/subprocess.h).
EXCLUDE='_NOT_BUILT$|^make_test_models$|^Speech\.EveryTrainingVariantSynthesisesAndChangesTheVoice$'
EXCLUDE+='|^AlsaRecoveryTest\.|^DaemonRealTime\.|^DaemonSoak\.|^DaemonReadersIntegration\.'
EXCLUDE+='|^Meshtalk(Animate|Eval|EvalReal|Retarget|Dub|Model|Quantcheck|Bench)\.|^DaemonEval\.'
EXCLUDE+='|^shm_install$'
(cd "$BUILD" && MT_TEST_EMULATOR="$(command -v qemu-aarch64) -L $SYSROOT" \
  ctest -j "$(nproc)" -LE slow -FS test_models -E "$EXCLUDE" --timeout 900 --output-on-failure)
# The int8 kernels on the CPU models qemu has: no dot product, dot product, and i8mm too
# (native_test's Int8Matrix tests run every kernel the CPU reports), and on each the device
# model file's animation against the one the native build made (reference_test).
for cpu in cortex-a53 cortex-a76 max; do
  all=""
  for t in "native_test --gtest_filter=Int8Matrix.*" reference_test; do
    read -r -a cmd <<<"$t"
    if ! out=$(QEMU_CPU=$cpu qemu-aarch64 -L "$SYSROOT" "$BUILD/tests/${cmd[0]}" "${cmd[@]:1}" 2>&1); then
      echo "$out"
      echo "cross-arm64: ${cmd[0]} failed on -cpu $cpu" >&2
      exit 1
    fi
    all+=$out$'\n'
  done
  echo "cross-arm64: -cpu $cpu: $(grep -o 'int8 kernels tested: .*' <<<"$all"), exact;" \
    "$(grep -o 'reference: .*' <<<"$all")"
done
echo "cross-arm64: tests passed in $(($(date +%s) - start)) s"
