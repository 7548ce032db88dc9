#!/usr/bin/env bash
# The main job: meshtalkd on the simulated microphone (real speech from the alsa-utils
# recordings, at real-time pace) -> the model -> the shared-memory segment; `meshtalk watch`
# reports what a renderer receives, `meshtalk record` keeps the frames and `meshtalk-lab render`
# turns them into demo.mp4 with the sound.
#   scripts/demo.sh
# Model: the shipped default model's device model file, models/model_int8.mtd (models/MODEL.md);
# in a checkout without it, the tiny test model's (made once by tests/runtime/make_test_models.sh, about
# 2 minutes; it moves the face, but is far from good lips).
set -euo pipefail
cd "$(dirname "$0")/.."

scripts/setup.sh
if [ ! -f build/build.ninja ]; then
  echo "demo: configuring (first run only)..."
  cmake -S . -B build -G Ninja >/dev/null
fi
echo "demo: building meshtalkd, meshtalk and meshtalk-lab..."
# default_template: models/template.ply, meshtalkd's template beside the model (from the face
# model, when ../shared/facekit is there).
targets=(meshtalkd meshtalk meshtalk-lab)
ninja -C build -t targets all | grep -q '^default_template:' && targets+=(default_template)
cmake --build build --target "${targets[@]}" >/dev/null

model=models/model_int8.mtd
if [ ! -f "$model" ]; then
  model=build-test-models/model_int8.mtd
  if [ ! -f "$model" ]; then
    echo "demo: $PWD/models/model_int8.mtd is missing; training the tiny test model instead (about 2 minutes)..."
    tests/runtime/make_test_models.sh "$PWD/build-test-models" "$PWD/build/bin/meshtalk-lab" >/dev/null
  fi
fi

shm=/meshtalk-demo-$$
out=${DEMO_OUT:-$PWD/demo}
rm -rf "$out/frames"
mkdir -p "$out"
# Real speech no one here made: the alsa-utils recordings, one after another (about 8 s).
sounds=/usr/share/sounds/alsa
wav=$out/speech.wav
ffmpeg -loglevel error -y -i $sounds/Front_Center.wav -i $sounds/Front_Left.wav \
  -i $sounds/Front_Right.wav -i $sounds/Rear_Center.wav -i $sounds/Side_Left.wav \
  -filter_complex concat=n=5:v=0:a=1 -ar 16000 -ac 1 "$wav"

build/bin/meshtalk record --shm "$shm" --out "$out/frames" --frames 0 --wait-ms 60000 \
  --timeout-ms -1 --json > "$out/record.json" &
recorder=$!
build/bin/meshtalk watch --shm "$shm" --timeout-ms -1 --wait-ms 60000 &
watcher=$!
trap 'kill $recorder $watcher 2>/dev/null || true' EXIT
# The daemon stops by itself (exit 0) after the last frame of a sim: file.
build/bin/meshtalkd --model "$model" --audio "sim:$wav" --gpio none --shm "$shm"
kill -INT $recorder $watcher
wait $recorder $watcher || true
trap - EXIT
echo "demo: rendering $out/demo.mp4..."
build/bin/meshtalk-lab render --meshes "$out/frames" --out "$out/demo.mp4" --audio "$wav" --quiet
echo "demo: the video is $out/demo.mp4 (model $model; frames in $out/frames)"
