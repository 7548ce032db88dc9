#!/usr/bin/env bash
# Installs every Debian 12 package meshtalk-edge needs to build, test and run. Idempotent:
# prints nothing and changes nothing when everything is already there.
set -euo pipefail

PACKAGES=(
  # build
  build-essential cmake ninja-build pkg-config git
  # fuzzing (scripts/fuzz.sh): clang 14 and its libFuzzer / sanitizer runtimes
  clang libclang-rt-14-dev
  # tests, benchmarks
  libgtest-dev libgmock-dev libbenchmark-dev
  # hal: ALSA capture (+ alsa-utils for arecord/aplay and the demo's speech recordings),
  # libgpiod 1.6, libsoxr resampling
  libasound2-dev alsa-utils libgpiod-dev libsoxr-dev
  # sim: audio files; speech synthesis and its word list; the renderer's PNG and video
  libsndfile1-dev libespeak-ng-dev espeak-ng-data flite1-dev wamerican libpng-dev ffmpeg
  # festival (festival_engine.h: the program, no library) and its recorded voices
  festival festvox-kallpc16k festvox-kdlpc16k festvox-us-slt-hts
  # meshes (record, face model), JSON (face-model manifest, datasets)
  libopenmesh-dev nlohmann-json3-dev
  # training/: Debian's PyTorch 1.13 for /usr/bin/python3 (the device's libtorch version),
  # with OpenBLAS (without it torch falls back to the slow reference BLAS)
  python3-torch python3-numpy python3-tqdm python3-pytest libopenblas0-pthread
  # inference/: libtorch 1.13 (C++) for mt::runtime
  libtorch-dev
  # meshtalkd: TOML configuration, systemd notifications
  libtomlplusplus-dev libsystemd-dev
  # sim/align (meshtalk-lab eval-real): pocketsphinx forced phone alignment, its US-English
  # acoustic model and CMU dictionary, and the recordings of the development list
  # (docs/real-speech/dev.tsv) and of tests/runtime/align_test
  libpocketsphinx-dev libsphinxbase-dev pocketsphinx-en-us pocketsphinx-testdata
)

missing=()
for p in "${PACKAGES[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done
[ ${#missing[@]} -eq 0 ] && exit 0

SUDO=""
if [ "$(id -u)" -ne 0 ]; then
  command -v sudo >/dev/null || { echo "setup: need root or sudo to install: ${missing[*]}" >&2; exit 1; }
  SUDO=sudo
fi
echo "setup: installing ${missing[*]}"
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
echo "setup: done"
