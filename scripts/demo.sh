#!/usr/bin/env bash
# The main job: meshtalkd on the simulated microphone (real speech from the alsa-utils
# recordings, at real-time pace) -> the model -> the shared-memory segment; `meshtalk watch`
# reports what a renderer receives, `meshtalk record` keeps the frames and `meshtalk render`
# turns them into demo.mp4 with the sound.
#   scripts/demo.sh [SECONDS]
# Model: models/model_int8.pt when the shipped default model is there (issue 7: not yet),
# otherwise the tiny test model (made once by tests/runtime/make_test_models.sh, about
# 2 minutes; it moves the face, but is far from good lips).
set -euo pipefail
cd "$(dirname "$0")/.."
seconds=${1:-10}

scripts/setup.sh
if [ ! -f build/build.ninja ]; then
  echo "demo: configuring (first run only)..."
  cmake -S . -B build -G Ninja >/dev/null
fi
echo "demo: building meshtalk and meshtalkd..."
cmake --build build --target meshtalk meshtalkd >/dev/null

model=models/model_int8.pt
if [ ! -f "$model" ]; then
  model=build-test-models/model_int8.pt
  if [ ! -f "$model" ]; then
    echo "demo: no shipped model yet; training the tiny test model (about 2 minutes)..."
    tests/runtime/make_test_models.sh "$PWD/build-test-models" "$PWD/build/bin/meshtalk" >/dev/null
  fi
fi

shm=/meshtalk-demo-$$
wav=/usr/share/sounds/alsa/Front_Center.wav
out=${DEMO_OUT:-$PWD/demo}
rm -rf "$out/frames"
mkdir -p "$out"
build/bin/meshtalkd --model "$model" --audio "sim:$wav" --loop --gpio none --shm "$shm" &
daemon=$!
trap 'kill $daemon 2>/dev/null || true' EXIT
frames=$(( seconds * 30 ))
build/bin/meshtalk record --shm "$shm" --out "$out/frames" --frames "$frames" --wait-ms 30000 \
  --timeout-ms 5000 --json > "$out/record.json" &
recorder=$!
build/bin/meshtalk watch --shm "$shm" --frames "$frames" --timeout-ms 5000 --wait-ms 30000
wait $recorder
kill -TERM $daemon
wait $daemon || true
trap - EXIT
echo "demo: rendering $out/demo.mp4..."
# The sound of the recording, as long as the frames (the clip loops in the daemon).
build/bin/meshtalk render --meshes "$out/frames" --out "$out/demo.mp4" --audio "$wav" --quiet
echo "demo: the video is $out/demo.mp4 (model $model; frames in $out/frames)"
