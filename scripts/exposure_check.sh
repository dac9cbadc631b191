#!/usr/bin/env bash
# The README's exposure table ("From a face photo"): the first 30 albedos of a held-out set, as
# simulated and with a random gain each (log-uniform ×0.5 to ×2, clipped at 1), through
# `decompose --checkpoint $RUN` without and with the exposure search ($ROUNDS, default "0 4 6":
# none, 4 rounds, and the 6 `synthesize --photo` uses), scored by examples/score_decomposition.rs;
# examples/scale_albedos.rs makes the sets (16-bit PNGs).
#   scripts/exposure_check.sh            # or ROUNDS="6" scripts/exposure_check.sh
# RUN (default runs/default) and DATA (default runs/heldout_seed2026, simulated if absent) pick
# the checkpoint and the held-out set; TAG (default ho30) names the sets and decompositions in
# runs/. The calibrated rows:
#   RUN=runs/calibrated DATA=runs/heldout_seed2026_d65_canon40d TAG=cal30 ROUNDS="0 4 6 8" \
#     scripts/exposure_check.sh
set -euo pipefail
cd "$(dirname "$0")/.."
run=${RUN:-runs/default}
data=${DATA:-runs/heldout_seed2026}
tag=${TAG:-ho30}
bin=target/release/biofacenet
cargo build --release --quiet --bin biofacenet --example score_decomposition --example scale_albedos
score=target/release/examples/score_decomposition
if [ ! -d "$data" ]; then
  if [ "$data" = runs/heldout_seed2026 ]; then
    "$bin" simulate --out "$data" --count 120 --size 64 --seed 2026
  else
    echo "no $data (scripts/evaluate_blood.sh simulates the calibrated set)" >&2
    exit 2
  fi
fi
scale=target/release/examples/scale_albedos
"$scale" "$data" runs/${tag}_native 1 30
"$scale" "$data" runs/${tag}_random random 30
for set in native random; do
  for rounds in ${ROUNDS:-0 4 6}; do
    start=$SECONDS
    out=runs/dec_${set}_ex$rounds
    [ "$tag" = ho30 ] || out=runs/dec_${tag}_${set}_ex$rounds
    "$bin" decompose --checkpoint "$run" --input runs/${tag}_$set --out "$out" --force --exposure $rounds
    echo "== $set, exposure rounds $rounds: $((SECONDS - start)) s"
    "$score" "$out" runs/${tag}_$set | grep -E "	all	"
  done
done
