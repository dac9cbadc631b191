#!/usr/bin/env bash
# The main rPPG job: make a balanced training set with our generator (configs/rppg_train_set.toml:
# 60 identities, Fitzpatrick I–VI equally, 30 s each at 144 px, light, camera, SH, flicker, exposure, noise
# and head motion varied), train PhysNet on it (configs/rppg.toml: 24 px, chunks of 128, Adam
# 1e-3), and score it on the held-out set (configs/rppg_test_set.toml: other identities, the 8
# cameras and the PPG recording training never saw, another seed) beside POS and CHROM; then
# on the same held-out videos framed as a webcam frames a face (configs/rppg_test_framed.toml:
# 256 px, the face 0.38–0.48 of the frame, so the crop holds background around it).
# It scores each held-out set twice: the toolbox's HR (the periodogram's peak, evaluate.json,
# evaluate_framed.json) and the harmonic rule (`--hr harmonic`, evaluate_harmonic.json,
# evaluate_framed_harmonic.json).
# Usage: scripts/rppg_main.sh [OUT]   (RESUME=1 continues an interrupted training;
#        CONFIG=configs/rppg_prn.toml trains PRN instead, 36 min here)
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-runs/rppg_main}
BIN=target/release/biofacenet
cargo build --release --quiet
mkdir -p "$OUT"
start=$(date +%s)
$BIN dataset --config configs/rppg_train_set.toml --out "$OUT/train_set" > "$OUT/train_set.json"
$BIN dataset --config configs/rppg_test_set.toml --out "$OUT/test_set" > "$OUT/test_set.json"
$BIN dataset --config configs/rppg_test_framed.toml --out "$OUT/test_framed" > "$OUT/test_framed.json"
made=$(date +%s)
$BIN rppg train --data "$OUT/train_set" --out "$OUT/run" --cache "$OUT/cache" \
    --config "${CONFIG:-configs/rppg.toml}" ${RESUME:+--resume} > "$OUT/train.json"
trained=$(date +%s)
$BIN rppg evaluate --checkpoint "$OUT/run" --data "$OUT/test_set" --cache "$OUT/cache" --baselines > "$OUT/evaluate.json"
$BIN rppg evaluate --checkpoint "$OUT/run" --data "$OUT/test_set" --cache "$OUT/cache" --baselines \
    --hr harmonic > "$OUT/evaluate_harmonic.json"
$BIN rppg evaluate --checkpoint "$OUT/run" --data "$OUT/test_framed" --cache "$OUT/cache" --baselines \
    > "$OUT/evaluate_framed.json"
$BIN rppg evaluate --checkpoint "$OUT/run" --data "$OUT/test_framed" --cache "$OUT/cache" --baselines \
    --hr harmonic > "$OUT/evaluate_framed_harmonic.json"
done_=$(date +%s)
echo "datasets $((made - start)) s, training $((trained - made)) s, evaluation $((done_ - trained)) s, total $((done_ - start)) s" | tee "$OUT/times.txt"
