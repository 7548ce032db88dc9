#!/usr/bin/env bash
# Makes models of the default architecture for `meshtalk bench`, trained for ONE iteration:
# speed does not depend on the weights, so these measure the shipped sizes (H=16, C=128,
# 6,706 vertices) and the paper's H=64 without hours of training. Never use them for quality.
#   scripts/bench-models.sh [OUT]     (default build-bench-models/; needs build/bin/meshtalk-lab)
# then e.g.  build/bin/meshtalk-lab bench --model OUT/h16/model_int8.pt --json
#            build/bin/meshtalk-lab bench --model OUT/h64/model_int8.pt --heads 64 --json
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-build-bench-models}
data=$out/dataset
mkdir -p "$out"
if [ ! -f "$data/dataset.json" ]; then
  build/bin/meshtalk-lab dataset --out "$data" --train-identities 2 --val-identities 1 \
    --test-identities 1 --sentences-per-identity 2 --json >/dev/null
fi
for heads in 16 64; do
  run=$out/h$heads
  [ -f "$run/model_int8.pt" ] && continue
  /usr/bin/python3 -m training.recipe --config default --data "$data" --out "$run" --no-progress \
    --no-baseline --set model.heads=$heads --set train.step1_iters=1 --set train.step2_iters=1 \
    --set train.val_every=1 --set train.ckpt_every=1 --set train.val_batches=1
done
echo "bench models in $out: h16/ and h64/ each with model.pt and model_int8.pt"
