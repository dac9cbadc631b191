#!/usr/bin/env bash
# Reproduces the README's refinement table: the default run scored on the seed-2026 held-out
# set with the encoder alone, with the default per-pixel refinement, with the light / camera
# search and joint refinement, and under a calibrated (known) light and camera.
#   scripts/evaluate_refinement.sh [RUN]
set -euo pipefail
cd "$(dirname "$0")/.."
run=${1:-runs/default}
bin=target/release/biofacenet
cargo build --release --quiet
heldout=runs/heldout_seed2026
calibrated=runs/heldout_seed2026_d65_canon40d
scene=configs/scenes/fixed_d65_canon40d.toml
[ -d "$heldout" ] || "$bin" simulate --out "$heldout" --count 120 --size 64 --seed 2026
[ -d "$calibrated" ] || "$bin" simulate --out "$calibrated" --count 120 --size 64 --seed 2026 --scene "$scene"
row() { # name, then evaluate's extra arguments
  local name=$1; shift
  local t0=$(date +%s)
  "$bin" evaluate --checkpoint "$run" "$@" > "$run/eval_$name.json"
  local t1=$(date +%s)
  python3 - "$run/eval_$name.json" "$name" "$((t1 - t0))" <<'PY'
import json, sys
m = json.load(open(sys.argv[1]))
g = {x[0]: x[4] for x in m["groups"]}
f = lambda v: "—" if v is None else f"{v:.1f}"
print(f"| {sys.argv[2]} | {m['fmel_r']:.3f} | {m['fblood_r']:.3f} | {m['fblood_r_within']:.3f} | "
      f"{g['I-II']:.2f} / {g['III-IV']:.2f} / {g['V-VI']:.2f} | {m['fblood_mae']:.4f} | {m['psnr_db']:.1f} | "
      f"{f(m.get('pca_psnr_db'))} / {f(m.get('truth_psnr_db'))} | {float(sys.argv[3]):.0f} s |")
PY
}
echo "| maps from | fmel r | fblood r | fblood r within images | fblood r I–II / III–IV / V–VI | fblood MAE | PSNR dB | PSNR dB, PCA-camera images: fit / truth decoded | time (120 images) |"
echo "|---|---|---|---|---|---|---|---|---|"
row encoder --data "$heldout" --refine 0
row refined --data "$heldout" --refine 10
row scene_search --data "$heldout" --refine 10 --refine-scene 30
row calibrated_encoder --data "$calibrated" --scene "$scene" --refine 0
row calibrated --data "$calibrated" --scene "$scene" --refine 10
