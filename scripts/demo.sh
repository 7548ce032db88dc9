#!/usr/bin/env bash
# The main job, as far as it exists today: the simulated microphone replays real speech (the
# alsa-utils recordings) at real-time pace into the shared-memory transport, and
# `meshtalk watch` attaches as a reader and reports what arrives. Until the model and daemon
# exist, the published mesh is the neutral face, unanimated, flagged speech/silence by level.
#   scripts/demo.sh [SECONDS]
set -euo pipefail
cd "$(dirname "$0")/.."
seconds=${1:-10}

scripts/setup.sh
if [ ! -x build/bin/meshtalk ]; then
  echo "demo: building (first run only)..."
  cmake -S . -B build -G Ninja >/dev/null
fi
cmake --build build --target meshtalk >/dev/null

shm=/meshtalk-demo-$$
wav=/usr/share/sounds/alsa/Front_Center.wav
build/bin/meshtalk feed --audio "sim:$wav" --loop --shm "$shm" --seconds "$seconds" &
feeder=$!
trap 'kill $feeder 2>/dev/null || true' EXIT
frames=$(( seconds * 30 - 30 ))
build/bin/meshtalk watch --shm "$shm" --frames "$frames" --timeout-ms 5000 --wait-ms 10000
wait $feeder
trap - EXIT
