#!/usr/bin/env bash
# A network trained at 30 fps reading videos filmed at 60 fps (`rppg::rate`): the main job's
# held-out config (configs/rppg_test_set.toml) cut to 12 identities of 30 s, made at 30 and at
# 60 fps (the same draws), both scored by `rppg evaluate --baselines`. The 60-fps videos are
# resampled to the network's 30 fps, frames and PPG; POS and CHROM are read at that rate too.
# Prints each set's HR MAE table against the true HR.
# Usage: scripts/rppg_rate_check.sh RUN [OUT]   (RUN: a trained `rppg train` run)
set -euo pipefail
cd "$(dirname "$0")/.."
RUN=$1
OUT=${2:-runs/rppg_rate_check}
BIN=target/release/biofacenet
cargo build --release --quiet
mkdir -p "$OUT"
for fps in 30 60; do
  sed "s/^fps = 30.0/fps = $fps.0/; s/^simulated = 24/simulated = 12/; s/^seconds = 60.0/seconds = 30.0/; s#\"\.\./data/ppg/#\"$PWD/data/ppg/#" \
      configs/rppg_test_set.toml > "$OUT/set$fps.toml"
  [ -d "$OUT/set$fps" ] || $BIN dataset --config "$OUT/set$fps.toml" --out "$OUT/set$fps" > /dev/null
  $BIN rppg evaluate --checkpoint "$RUN" --data "$OUT/set$fps" --cache "$OUT/cache" --split all \
      --baselines > "$OUT/evaluate$fps.json" 2> "$OUT/evaluate$fps.txt"
  echo "## filmed at $fps fps"
  sed -n '/^Against/,$p' "$OUT/evaluate$fps.txt"
done
