#!/usr/bin/env bash
# Reproduces the README's blood-identifiability table (examples/blood_identifiability.rs): does
# the colour error single out each held-out image's true blood level once the light and camera
# are unknown? Default decoder on all 120 held-out images (~16 min on 2 cores), then the decoder
# matched to the render on the first 24 (~23 min), then the blind start on the first 24 (~5 min).
#   scripts/blood_identifiability.sh
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --quiet --bin biofacenet --example blood_identifiability
bin=target/release/biofacenet
ex=target/release/examples/blood_identifiability
heldout=runs/heldout_seed2026
[ -d "$heldout" ] || "$bin" simulate --out "$heldout" --count 120 --size 64 --seed 2026
"$ex" "$heldout" configs/scenes/albedo.toml 40 120 > runs/blood_identifiability_10nm.tsv
tail -9 runs/blood_identifiability_10nm.tsv
"$ex" "$heldout" configs/scenes/albedo_matched_5nm.toml 40 24 > runs/blood_identifiability_matched.tsv
tail -9 runs/blood_identifiability_matched.tsv
START=search "$ex" "$heldout" configs/scenes/albedo.toml 40 24 > runs/blood_identifiability_blind.tsv
tail -9 runs/blood_identifiability_blind.tsv
