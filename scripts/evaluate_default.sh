#!/usr/bin/env bash
# Reproduces the README's decomposition-accuracy table: train the default config (if the run
# does not exist yet), simulate a held-out set with a seed training never uses, evaluate.
#   scripts/evaluate_default.sh [RUN] [HELDOUT]
set -euo pipefail
cd "$(dirname "$0")/.."
run=${1:-runs/default}
heldout=${2:-runs/heldout_seed2026}
bin=target/release/biofacenet
cargo build --release --quiet
[ -f "$run/checkpoint/state.json" ] || (time "$bin" train --out "$run")
[ -d "$heldout" ] || "$bin" simulate --out "$heldout" --count 120 --size 64 --seed 2026
"$bin" evaluate --checkpoint "$run" --data "$heldout"
