#!/usr/bin/env bash
# Reproduces the README's blood tables ("Blood maps: the decoder teaches the encoder"): the
# default main job and the calibrated run (trained if they do not exist yet, seed 42), scored
# on held-out sets simulated with seed 2026 (never used in training): the encoder alone
# (`evaluate --refine 0`), and the files `decompose` writes on each run's default path, scored
# by examples/score_decomposition.rs; then the learning curves of both runs.
#   scripts/evaluate_blood.sh
set -euo pipefail
cd "$(dirname "$0")/.."
bin=target/release/biofacenet
cargo build --release --quiet --bin biofacenet --example score_decomposition
score=target/release/examples/score_decomposition
heldout=runs/heldout_seed2026
calibrated=runs/heldout_seed2026_d65_canon40d
[ -f runs/default/model.safetensors ] || (time "$bin" train --out runs/default)
[ -f runs/calibrated/model.safetensors ] ||
  (time "$bin" train --config configs/calibrated.toml --out runs/calibrated)
[ -d "$heldout" ] || "$bin" simulate --out "$heldout" --count 120 --size 64 --seed 2026
[ -d "$calibrated" ] || "$bin" simulate --out "$calibrated" --count 120 --size 64 --seed 2026 \
  --scene configs/scenes/fixed_d65_canon40d.toml
for pair in "default $heldout" "calibrated $calibrated"; do
  set -- $pair
  run=runs/$1
  "$bin" evaluate --checkpoint "$run" --data "$2" --refine 0 > "$run/eval_encoder.json"
  start=$SECONDS
  "$bin" decompose --checkpoint "$run" --input "$2" --out "$run/decomposed" --force
  echo "$1: decompose of 120 images took $((SECONDS - start)) s"
  "$score" "$run/decomposed" "$2" | tee "$run/decomposed_scores.tsv"
done
"$bin" bench --only curves --checkpoint runs/calibrated --baseline runs/default --out runs/curves
