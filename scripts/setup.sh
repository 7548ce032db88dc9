#!/usr/bin/env bash
# Installs every Debian 12 package meshtalk-edge needs to build, test and run. Idempotent:
# prints nothing and changes nothing when everything is already there.
#   scripts/setup.sh            everything: the device part, the lab and the tests
#   scripts/setup.sh --device   only what the device part needs (cmake -DMT_LAB=OFF: meshtalkd,
#                               the device tool meshtalk, libmeshtalk-client)
set -euo pipefail

DEVICE_PACKAGES=(
  # build
  build-essential cmake ninja-build pkg-config
  # hal: ALSA capture, libgpiod 1.6, libsoxr resampling; sim: audio files (mt::sim, the
  # simulated microphone the tests and the demo drive meshtalkd through)
  libasound2-dev libgpiod-dev libsoxr-dev libsndfile1-dev
  # meshes (the template, record), JSON (meta.json)
  libopenmesh-dev nlohmann-json3-dev
  # meshtalkd: TOML configuration, systemd notifications, OSC (the VMC and VRChat senders)
  libtomlplusplus-dev libsystemd-dev liblo-dev
)
LAB_PACKAGES=(
  git
  # fuzzing (scripts/fuzz.sh): clang 14 and its libFuzzer / sanitizer runtimes
  clang libclang-rt-14-dev
  # tests, benchmarks
  libgtest-dev libgmock-dev libbenchmark-dev
  # inference/ mt::torchscript (TorchScript model files, for the lab and the tests; the device
  # runs device model files without it): libtorch 1.13 (C++) with OpenBLAS (without it torch
  # falls back to the slow reference BLAS)
  libtorch-dev libopenblas0-pthread
  # arecord/aplay and the demo's speech recordings
  alsa-utils
  # the synthetic world: speech synthesis and its word list; the renderer's PNG and video
  libespeak-ng-dev espeak-ng-data flite1-dev wamerican libpng-dev ffmpeg
  # festival (festival_engine.h: the program, no library) and its recorded voices
  festival festvox-kallpc16k festvox-kdlpc16k festvox-us-slt-hts
  # training/: Debian's PyTorch 1.13 for /usr/bin/python3 (the device's libtorch version)
  python3-torch python3-numpy python3-tqdm python3-pytest
  # sim/align (meshtalk-lab eval-real): pocketsphinx forced phone alignment, its US-English
  # acoustic model and CMU dictionary, and the recordings of the development list
  # (docs/real-speech/dev.tsv) and of tests/runtime/align_test
  libpocketsphinx-dev libsphinxbase-dev pocketsphinx-en-us pocketsphinx-testdata
)
PACKAGES=("${DEVICE_PACKAGES[@]}")
case "${1:-}" in
  --device) ;;
  "") PACKAGES+=("${LAB_PACKAGES[@]}") ;;
  *) echo "usage: scripts/setup.sh [--device]" >&2; exit 2 ;;
esac

exec "$(dirname "$0")/install-missing.sh" setup "${PACKAGES[@]}"
