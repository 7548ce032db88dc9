#!/usr/bin/env bash
# The Debian packages of the device part (cmake/MtPackage.cmake), and their install test
# (issue 19):
#
#   scripts/package.sh build   configure build-deb/ (the device part, prefix /usr), build it,
#                              make the packages (build-deb/packages/*.deb) and run lintian
#   scripts/package.sh test    ... then install them with apt into a clean Debian 12 root made
#                              by mmdebstrap, check the user, conffile and unit there, run
#                              meshtalkd from the installed paths on a simulated microphone as
#                              its user, read frames with a C program built against the
#                              installed -dev package (pkg-config and CMake), stop it, and
#                              purge the packages
#   scripts/package.sh build|test --arm64
#                              the arm64 packages, cross-built in build-deb-arm64/ against
#                              scripts/cross-arm64.sh's sysroot; their test unpacks them and
#                              runs the daemon and the reader from there under qemu (without
#                              binfmt_misc an arm64 root cannot run its maintainer scripts:
#                              those are tested on amd64)
#
# The packages hold the shipped model's face data (models/template.ply, expressions.bin),
# which a lab build writes from the face model: build/ must have been built (scripts/test.sh
# does that first). The test needs root (chroot) and the package archive.
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD
STEP=test
ARCH=$(dpkg --print-architecture)
for a in "$@"; do
  case "$a" in
    build | test) STEP=$a ;;
    --arm64) ARCH=arm64 ;;
    *)
      echo "usage: scripts/package.sh [build|test] [--arm64]" >&2
      exit 2
      ;;
  esac
done
start=$(date +%s)
say() { echo "package: $* ($(($(date +%s) - start)) s)"; }

# ---- host tools --------------------------------------------------------------------------
scripts/install-missing.sh package dpkg-dev file lintian help2man mmdebstrap pkg-config
for f in models/model_int8.mtd models/template.ply models/expressions.bin models/LICENSE.facekit; do
  if [ ! -f "$f" ]; then
    echo "package: $f is missing: the packages ship it (a lab build writes the face data:" \
      "cmake --build build --target default_template)" >&2
    exit 1
  fi
done

# ---- build -------------------------------------------------------------------------------
BUILD=build-deb
cross=()
if [ "$ARCH" = arm64 ] && [ "$(dpkg --print-architecture)" != arm64 ]; then
  BUILD=build-deb-arm64
  SYSROOT=$(scripts/cross-arm64.sh sysroot | sed -n 's/^cross-arm64: sysroot //p')
  cross=(-DCMAKE_TOOLCHAIN_FILE="$ROOT/cmake/toolchain-aarch64.cmake" -DMT_ARM64_SYSROOT="$SYSROOT")
  # A build made against another sysroot has its libraries' paths cached: start it afresh.
  if [ -f "$BUILD/CMakeCache.txt" ] &&
    ! grep -qx "MT_ARM64_SYSROOT:[A-Z]*=$SYSROOT" "$BUILD/CMakeCache.txt"; then
    rm -rf "$BUILD"
  fi
fi
say "configure and build $BUILD (the device part for $ARCH, prefix /usr)"
# /lib/systemd/system: where Debian 12's packages keep their units (lintian checks it).
cmake -S . -B $BUILD -G Ninja -DMT_LAB=OFF -DMT_WERROR=ON -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DCMAKE_INSTALL_PREFIX=/usr -DMT_SYSTEMD_UNIT_DIR=/lib/systemd/system "${cross[@]}" >/dev/null
cmake --build $BUILD -j "$(nproc)"
rm -rf $BUILD/packages
(cd $BUILD && cpack -G DEB >/dev/null)
mapfile -t DEBS < <(ls $BUILD/packages/*.deb)
for d in "${DEBS[@]}"; do
  printf '  %-48s %8s bytes  Depends: %s\n' "$(basename "$d")" "$(stat -c %s "$d")" \
    "$(dpkg-deb -f "$d" Depends)"
done
say "lintian"
# Root is not recommended to run lintian, not forbidden: the note is noise here.
if ! out=$(lintian --tag-display-limit 0 --fail-on error,warning "${DEBS[@]}" 2>&1); then
  echo "$out" | grep -v 'running with root privileges' >&2
  echo "package: lintian found problems (above)" >&2
  exit 1
fi
say "lintian clean: ${#DEBS[@]} packages in $BUILD/packages"
[ "$STEP" = build ] && exit 0

check() {  # what, command...
  local what=$1
  shift
  if ! "$@" >/dev/null; then
    echo "package: FAILED: $what ($*)" >&2
    exit 1
  fi
  echo "  ok: $what"
}

# ---- the cross-built packages: unpacked, run under qemu ----------------------------------
if [ ${#cross[@]} -gt 0 ]; then
  WORK=$(mktemp -d /tmp/meshtalk-package-$ARCH.XXXXXX)
  DAEMON_PID=""
  trap '[ -n "$DAEMON_PID" ] && kill "$DAEMON_PID" 2>/dev/null; rm -rf "$WORK"' EXIT
  R=$WORK/root
  for d in "${DEBS[@]}"; do dpkg-deb -x "$d" "$R"; done
  LIB=$R/usr/lib/aarch64-linux-gnu
  # qemu -L: the sysroot's libraries first, then the host's paths (the unpacked files).
  q() { qemu-aarch64 -L "$SYSROOT" -E LD_LIBRARY_PATH="$LIB" "$@"; }
  say "checking the unpacked packages under qemu"
  check "meshtalk --version" q "$R/usr/bin/meshtalk" --version
  check "meshtalkd --version" q "$R/usr/bin/meshtalkd" --version
  check "meshtalkd --check-config with the packaged configuration and model" \
    q "$R/usr/bin/meshtalkd" --config "$R/etc/meshtalk/meshtalkd.toml" \
    --model "$R/usr/share/meshtalk/model_int8.mtd" --audio sim:tone:220 --check-config
  say "building the reader against the unpacked libmeshtalk-client-dev"
  flags=$(PKG_CONFIG_LIBDIR=$LIB/pkgconfig PKG_CONFIG_SYSROOT_DIR=$R pkg-config --cflags --libs \
    meshtalk-client)
  # shellcheck disable=SC2086  # the flags are words
  aarch64-linux-gnu-gcc --sysroot="$SYSROOT" -std=c11 -Wall -Wextra -Wpedantic -Werror \
    tests/packaging/read_frame.c $flags -lm -o "$WORK/read_frame_pc"
  cmake -S tests/packaging -B "$WORK/cmake-consumer" -G Ninja "${cross[@]}" \
    -DMeshtalkClient_DIR="$LIB/cmake/MeshtalkClient" >/dev/null
  cmake --build "$WORK/cmake-consumer" >/dev/null
  say "running the packaged meshtalkd under qemu on a simulated microphone"
  shm=/meshtalk-package-arm64-$$
  mkdir -m 0700 "$WORK/run"
  # qemu itself in the background (not through q, whose subshell would take the signal).
  RUNTIME_DIRECTORY=$WORK/run qemu-aarch64 -L "$SYSROOT" -E LD_LIBRARY_PATH="$LIB" \
    "$R/usr/bin/meshtalkd" --config "$R/etc/meshtalk/meshtalkd.toml" \
    --model "$R/usr/share/meshtalk/model_int8.mtd" --audio sim:babble:1 --loop --shm "$shm" \
    >"$WORK/daemon.log" 2>&1 &
  DAEMON_PID=$!
  for _ in $(seq 300); do [ -e "/dev/shm${shm}" ] && break; sleep 0.1; done
  rc=0
  q "$WORK/read_frame_pc" "$shm" 10 || rc=1
  q "$WORK/cmake-consumer/read_frame" "$shm" 10 || rc=1
  kill -TERM "$DAEMON_PID"
  wait "$DAEMON_PID" || { echo "meshtalkd exited $?" >&2; rc=1; }
  DAEMON_PID=""
  if [ $rc -ne 0 ] || [ -e "/dev/shm${shm}" ]; then
    cat "$WORK/daemon.log" >&2
    echo "package: FAILED: the packaged daemon and reader under qemu (daemon log above)" >&2
    exit 1
  fi
  say "the $ARCH packages ran under qemu: daemon, library and reader"
  exit 0
fi

# ---- install test in a clean root --------------------------------------------------------
if [ "$(id -u)" -ne 0 ]; then
  echo "package: the install test needs root (mmdebstrap, chroot)" >&2
  exit 1
fi
WORK=$(mktemp -d /tmp/meshtalk-package.XXXXXX)
CHROOT=$WORK/root
DAEMON_PID=""
cleanup() {
  [ -n "$DAEMON_PID" ] && kill "$DAEMON_PID" 2>/dev/null || true
  rm -rf "$WORK"
}
trap cleanup EXIT
SOURCES=/etc/apt/sources.list.d/debian.sources
[ -f "$SOURCES" ] || SOURCES=/etc/apt/sources.list
say "making a clean Debian 12 root and installing the packages there with apt"
# apt resolves the packages' Depends from the archive, as on a headset: what they computed
# must be enough. The host's own package sources (a file given as the mirror); the packages are
# copied in and installed by mmdebstrap's customize hooks, with /proc and /dev mounted.
if ! mmdebstrap --verbose --variant=apt \
  --customize-hook="copy-in ${DEBS[*]} /tmp" \
  --customize-hook='chroot "$1" sh -c "DEBIAN_FRONTEND=noninteractive apt-get install -y /tmp/*.deb"' \
  --customize-hook='rm -f "$1"/tmp/*.deb' \
  bookworm "$CHROOT" "$SOURCES" >"$WORK/mmdebstrap.log" 2>&1; then
  tail -40 "$WORK/mmdebstrap.log" >&2
  echo "package: FAILED: the root or the install (mmdebstrap's log above)" >&2
  exit 1
fi
grep -E '^(Setting up|Unpacking) (meshtalk|libmeshtalk)' "$WORK/mmdebstrap.log" | sed 's/^/  /'
in_root() { unshare --mount --fork sh -c "mount -t proc proc '$CHROOT/proc' &&
  mount -t tmpfs -o mode=1777 tmpfs '$CHROOT/dev/shm' && exec chroot '$CHROOT' $*"; }

say "checking the installed packages"
check "the system user meshtalk exists" chroot "$CHROOT" getent passwd meshtalk
check "meshtalk is in the audio and gpio groups" \
  sh -c "chroot '$CHROOT' id -nG meshtalk | tr ' ' '\n' | grep -qx audio &&
         chroot '$CHROOT' id -nG meshtalk | tr ' ' '\n' | grep -qx gpio"
check "/etc/meshtalk/meshtalkd.toml is a conffile" \
  sh -c "chroot '$CHROOT' dpkg-query -W -f='\${Conffiles}' meshtalkd | grep -q /etc/meshtalk/meshtalkd.toml"
check "the unit names the installed daemon and configuration" \
  grep -q '^ExecStart=/usr/bin/meshtalkd --config /etc/meshtalk/meshtalkd.toml$' \
  "$CHROOT/lib/systemd/system/meshtalkd.service"
check "the unit is enabled (multi-user.target wants it)" \
  test -L "$CHROOT/etc/systemd/system/multi-user.target.wants/meshtalkd.service"
check "the configuration names the installed model" \
  grep -q '^path = "/usr/share/meshtalk/model_int8.mtd"$' "$CHROOT/etc/meshtalk/meshtalkd.toml"
check "the manual pages are installed" \
  test -f "$CHROOT/usr/share/man/man8/meshtalkd.8.gz" -a -f "$CHROOT/usr/share/man/man1/meshtalk.1.gz"
check "meshtalk --version" chroot "$CHROOT" meshtalk --version
check "meshtalkd --check-config with the installed configuration" \
  in_root /usr/bin/meshtalkd --config /etc/meshtalk/meshtalkd.toml --audio sim:tone:220 --check-config

say "building the reader against the installed libmeshtalk-client-dev"
# pkg-config and CMake read the root's files as a program built on the headset would.
PCDIR=$CHROOT/usr/lib/$(dpkg-architecture -qDEB_HOST_MULTIARCH)/pkgconfig
flags=$(PKG_CONFIG_LIBDIR=$PCDIR PKG_CONFIG_SYSROOT_DIR=$CHROOT pkg-config --cflags --libs meshtalk-client)
# shellcheck disable=SC2086  # the flags are words
cc -std=c11 -Wall -Wextra -Wpedantic -Werror tests/packaging/read_frame.c $flags -lm \
  -o "$CHROOT/tmp/read_frame_pc"
cmake -S tests/packaging -B "$WORK/cmake-consumer" -G Ninja -DCMAKE_PREFIX_PATH="$CHROOT/usr" \
  -DCMAKE_FIND_PACKAGE_NO_PACKAGE_REGISTRY=ON >/dev/null
cmake --build "$WORK/cmake-consumer" >/dev/null
cp "$WORK/cmake-consumer/read_frame" "$CHROOT/tmp/read_frame_cmake"

say "running the installed meshtalkd as meshtalk on a simulated microphone"
speech=/usr/share/sounds/alsa/Front_Center.wav
audio=sim:tone:220
if [ -f "$speech" ]; then
  cp "$speech" "$CHROOT/tmp/speech.wav"
  audio=sim:/tmp/speech.wav
fi
mkdir -p "$CHROOT/run/meshtalk"
chroot "$CHROOT" chown meshtalk:meshtalk /run/meshtalk
chmod 0700 "$CHROOT/run/meshtalk"
# As systemd would start it: its user, its runtime directory, the installed configuration.
unshare --mount --fork sh -c "mount -t proc proc '$CHROOT/proc' &&
  mount -t tmpfs -o mode=1777 tmpfs '$CHROOT/dev/shm' &&
  chroot --userspec=meshtalk:meshtalk '$CHROOT' env RUNTIME_DIRECTORY=/run/meshtalk \
    /usr/bin/meshtalkd --config /etc/meshtalk/meshtalkd.toml --audio $audio --loop \
    >'$WORK/daemon.log' 2>&1 &
  daemon=\$!
  chroot '$CHROOT' meshtalk watch --shm /meshtalk --frames 1 --wait-ms 10000 >/dev/null 2>&1 || true
  rc=0
  chroot '$CHROOT' /tmp/read_frame_pc /meshtalk 30 || rc=1
  chroot '$CHROOT' /tmp/read_frame_cmake /meshtalk 30 || rc=1
  chroot '$CHROOT' meshtalk watch --shm /meshtalk --frames 30 --json >'$WORK/watch.log' 2>&1 || rc=1
  chroot '$CHROOT' stat -c '%U:%G %a %s bytes' /dev/shm/meshtalk >'$WORK/segment.txt'
  kill -TERM \$daemon
  wait \$daemon || { echo \"meshtalkd exited \$?\" >&2; rc=1; }
  [ ! -e '$CHROOT/dev/shm/meshtalk' ] || { echo 'the segment outlived the daemon' >&2; rc=1; }
  exit \$rc" || {
  echo "package: FAILED: the installed daemon and reader (daemon log below)" >&2
  cat "$WORK/daemon.log" "$WORK/watch.log" >&2 2>/dev/null || true
  exit 1
}
echo "  ok: meshtalk watch: $(tail -1 "$WORK/watch.log")"
check "the segment belonged to meshtalk, mode 0600: $(cat "$WORK/segment.txt")" \
  grep -q '^meshtalk:meshtalk 600 ' "$WORK/segment.txt"

say "purging the packages"
chroot "$CHROOT" env DEBIAN_FRONTEND=noninteractive apt-get purge -y -qq -o Dpkg::Use-Pty=0 \
  meshtalkd meshtalk-tools libmeshtalk-client-dev libmeshtalk-client0 >/dev/null
check "the purge removed the configuration and the model" \
  test ! -e "$CHROOT/etc/meshtalk/meshtalkd.toml" -a ! -e "$CHROOT/usr/share/meshtalk"
left=()
for d in "${DEBS[@]}"; do
  while IFS= read -r path; do
    [ -e "$CHROOT/$path" ] || [ -L "$CHROOT/$path" ] && left+=("$path")
  done < <(dpkg-deb --fsys-tarfile "$d" | tar -t | grep -v '/$')
done
check "no file of the packages is left (${left[*]:-none})" test ${#left[@]} -eq 0
say "the packages installed, ran and purged cleanly"
