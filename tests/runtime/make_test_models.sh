#!/usr/bin/env bash
# Makes the tiny models the runtime, CLI and daemon tests load (ctest fixture test_models):
# the tiny training recipe (dataset -> step 1 -> step 2 -> baseline -> float/int8 export),
# about 2 minutes on 2 cores, the int8 model's device model file (model_int8.mtd, what
# meshtalkd runs), remade whenever it is older than model_int8.pt or its writer changed, and a
# reference animation by it (reference/, remade likewise). Training is skipped when OUT already
# holds models made by the same training code and dataset generator (OUT/stamp).
#   tests/runtime/make_test_models.sh OUT MESHTALK_LAB_BINARY
set -euo pipefail
out=$1
meshtalk=$2
root="$(cd "$(dirname "$0")/../.." && pwd)"
stamp=$(cat "$0" "$root"/training/*.py "$root"/sim/talker/src/*.cpp | sha256sum | cut -c1-16)
# The face data the models ship with (meshtalkd's defaults beside the model: template.ply and
# the expression shapes of the blendshape weights, expressions.bin).
template() {
  [ -f "$out/template.ply" ] && [ -f "$out/expressions.bin" ] ||
    "$meshtalk" facekit template --out "$out/template.ply"
}
device() {
  if [ ! -f "$out/model_int8.mtd" ] || [ "$out/model_int8.mtd" -ot "$out/model_int8.pt" ] ||
     [ "$out/model_int8.mtd" -ot "$meshtalk" ]; then
    "$meshtalk" model device "$out/model_int8.pt" --out "$out/model_int8.mtd" >/dev/null
  fi
}
# The reference animation (tests/runtime/reference_test.cpp): the device model file on one test
# sequence, most likely codes, written by this (native) build for every other build to match;
# remade with the model file or the tool (whose Animator it is).
reference() {
  local first=$out/reference/frame_000000.ply
  if [ ! -f "$first" ] || [ "$first" -ot "$out/model_int8.mtd" ] || [ "$first" -ot "$meshtalk" ]; then
    rm -rf "$out/reference"
    cp "$out/dataset/test/seq_000000/audio.wav" "$out/reference.wav"
    "$meshtalk" animate --model "$out/model_int8.mtd" --template "$out/template.ply" \
      --audio "$out/reference.wav" --argmax --out "$out/reference" --quiet >/dev/null
  fi
}
if [ -f "$out/stamp" ] && [ "$(cat "$out/stamp")" = "$stamp" ] &&
   [ -f "$out/model.pt" ] && [ -f "$out/model_int8.pt" ] && [ -f "$out/baseline.pt" ]; then
  template
  device
  reference
  echo "test models in $out are up to date"
  exit 0
fi
rm -rf "$out"
mkdir -p "$out"
cd "$root"
# Without the waveform augmentation (training/augment.py): these models test the runtime's
# plumbing, and 200 iterations on degraded audio leave the tiny context model so unsure that
# int8 and float sampling part ways (Animator.TheInt8NativeContextStepStaysCloseToTheFloatLoop:
# 87 % of codes equal instead of >= 90 %). The recipe's augmentation has its own tests.
/usr/bin/python3 -m training.recipe --config tiny --out "$out/run" --meshtalk "$meshtalk" \
  --no-progress --set train.aug_wave=false
for f in model.pt model_int8.pt baseline.pt eval.json; do cp "$out/run/$f" "$out/$f"; done
ln -sfn run/dataset "$out/dataset"
template
device
reference
echo "$stamp" > "$out/stamp"
