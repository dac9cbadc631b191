#!/usr/bin/env bash
# The README's exposure table ("From a face photo"): the first 30 albedos of the held-out set
# (seed 2026), as simulated and with a random gain each (log-uniform ×0.5 to ×2, clipped at 1),
# through `decompose --checkpoint runs/default` without and with the exposure search ($ROUNDS,
# default "0 4": none, and the 4 rounds `synthesize --photo` uses),
# scored by examples/score_decomposition.rs; examples/scale_albedos.rs makes the sets (16-bit PNGs).
#   scripts/exposure_check.sh            # or ROUNDS="4" scripts/exposure_check.sh
set -euo pipefail
cd "$(dirname "$0")/.."
bin=target/release/biofacenet
cargo build --release --quiet --bin biofacenet --example score_decomposition --example scale_albedos
score=target/release/examples/score_decomposition
[ -d runs/heldout_seed2026 ] || "$bin" simulate --out runs/heldout_seed2026 --count 120 --size 64 --seed 2026
scale=target/release/examples/scale_albedos
"$scale" runs/heldout_seed2026 runs/ho30_native 1 30
"$scale" runs/heldout_seed2026 runs/ho30_random random 30
for set in native random; do
  for rounds in ${ROUNDS:-0 4}; do
    start=$SECONDS
    "$bin" decompose --checkpoint runs/default --input runs/ho30_$set \
      --out runs/dec_${set}_ex$rounds --force --exposure $rounds
    echo "== $set, exposure rounds $rounds: $((SECONDS - start)) s"
    "$score" runs/dec_${set}_ex$rounds runs/ho30_$set | grep -E "	all	"
  done
done
