#!/usr/bin/env bash
# Ships a trained run as the default model (issue 7): its int8 model and int8 regression
# baseline go into OUT (default models/; the float files are 170 and 84 MB at the default size,
# over the 80 MB that all shipped models may take, and the recipe remakes them), and the
# numbers of models/MODEL.md are measured into OUT:
#   eval_int8.json    meshtalk-lab eval of the shipped int8 files on the run's test split (sampling
#                     over 5 seeds, argmax, reconstruction, baseline, perplexity, lip errors per voice)
#   eval_float.json   the same for the run's float files, on the split's first FLOAT_SEQUENCES
#                     sequences (default 200: the float files take about 4 s per test sequence)
#   quantcheck.json   meshtalk-lab quantcheck, float against int8, on the same sequences
#   mouth_NAME.svg/.csv, mouth.json   animate --mouth on the recordings in /usr/share/sounds/alsa
#   front_center.mp4  the rendered video of one of them
#   recipe.json       the run's stage timings
#   [FLOAT_SEQUENCES=N] [KEEP_BASELINE=1] scripts/ship-model.sh RUN [OUT]   (needs build/bin/meshtalk-lab)
# KEEP_BASELINE=1: the run has no baseline (recipe --no-baseline); OUT's baseline_int8.pt
# stays and is the baseline of both evaluations (the float one too).
# The int8 evaluation and the float ones run side by side (one core each).
set -euo pipefail
cd "$(dirname "$0")/.."
run=${1:?usage: scripts/ship-model.sh RUN [OUT]}
out=${2:-models}
meshtalk=build/bin/meshtalk-lab
[ -x "$meshtalk" ] || { echo "ship-model: $meshtalk missing: build first" >&2; exit 1; }
keep=${KEEP_BASELINE:-0}
need=(model.pt model_int8.pt recipe.json dataset/test)
[ "$keep" = 1 ] || need+=(baseline.pt baseline.ckpt)
for f in "${need[@]}"; do
  [ -e "$run/$f" ] || { echo "ship-model: $run/$f missing: run the whole recipe first" >&2; exit 1; }
done
mkdir -p "$out"
if [ "$keep" = 1 ]; then
  [ -f "$out/baseline_int8.pt" ] || { echo "ship-model: KEEP_BASELINE=1 but $out/baseline_int8.pt is missing" >&2; exit 1; }
  echo "ship-model: keeping $out/baseline_int8.pt as the baseline (KEEP_BASELINE=1)"
  float_baseline="$out/baseline_int8.pt"
else
  if [ ! -f "$run/baseline_int8.pt" ]; then
    /usr/bin/python3 -m training.export --ckpt "$run/baseline.ckpt" --out "$run/baseline_int8.pt" --int8
  fi
  cp "$run/baseline_int8.pt" "$out/baseline_int8.pt"
  float_baseline="$run/baseline.pt"
fi
cp "$run/model_int8.pt" "$out/model_int8.pt"
# The device model file meshtalkd runs (docs/runtime.md, "Device model files").
"$meshtalk" model device "$out/model_int8.pt" --out "$out/model_int8.mtd"
cp "$run/recipe.json" "$out/recipe.json"
total=$(du -cb "$out"/*.pt "$out"/*.mtd | tail -1 | cut -f1)
echo "ship-model: $out/*.pt, *.mtd: $((total / 1000000)) MB"
if [ "$total" -gt 80000000 ]; then
  echo "ship-model: the model files take $total bytes, over the 80 MB budget" >&2
  exit 1
fi
split="$run/dataset/test"
nf=${FLOAT_SEQUENCES:-200}
echo "ship-model: evaluating on $split: int8 (all sequences) beside float and quantcheck (first $nf)"
"$meshtalk" eval --model "$out/model_int8.pt" --baseline "$out/baseline_int8.pt" --data "$split" \
  --json > "$out/eval_int8.json.tmp" &
int8=$!
if ! { "$meshtalk" eval --model "$run/model.pt" --baseline "$float_baseline" --data "$split" \
         --max-sequences "$nf" --json > "$out/eval_float.json.tmp" &&
       "$meshtalk" quantcheck --float "$run/model.pt" --int8 "$run/model_int8.pt" --data "$split" \
         --max-sequences "$nf" --json > "$out/quantcheck.json.tmp"; }; then
  kill "$int8" 2>/dev/null || true
  echo "ship-model: the float evaluation failed" >&2
  exit 1
fi
wait "$int8" || { echo "ship-model: the int8 evaluation failed" >&2; exit 1; }
for f in eval_int8 eval_float quantcheck; do mv "$out/$f.json.tmp" "$out/$f.json"; done
echo "ship-model: real speech (/usr/share/sounds/alsa)"
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
echo -n "{" > "$tmp/mouth.json"
sep=""
for wav in /usr/share/sounds/alsa/Front_Center.wav /usr/share/sounds/alsa/Front_Left.wav \
           /usr/share/sounds/alsa/Rear_Right.wav; do
  name=$(basename "$wav" .wav | tr 'A-Z' 'a-z')
  video=()
  [ "$name" = front_center ] && video=(--video "$out/front_center.mp4")
  "$meshtalk" animate --model "$out/model_int8.pt" --audio "$wav" --out "$tmp/$name" \
    --mouth "$out/mouth_$name.svg" "${video[@]}" --json > "$tmp/$name.json"
  echo -n "$sep\"$name\": $(cat "$tmp/$name.json")" >> "$tmp/mouth.json"
  sep=", "
done
echo "}" >> "$tmp/mouth.json"
cp "$tmp/mouth.json" "$out/mouth.json"
echo "ship-model: done; the numbers for $out/MODEL.md are in $out/*.json"
