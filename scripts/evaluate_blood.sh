#!/usr/bin/env bash
# Reproduces the README's blood tables ("Blood maps: the decoder teaches the encoder"): the
# default main job and the calibrated run (trained if they do not exist yet, seed 42), scored
# on held-out sets simulated with seeds 2026 and 2027 (never used in training): the encoder
# alone (`evaluate --refine 0 --refine-scene 0`), and the files `decompose` writes on each
# run's default path, scored by examples/score_decomposition.rs (and `evaluate` on the same
# path, for the breakdown's MAE, affine RMSE and blood visibility); then the learning curves.
#   scripts/evaluate_blood.sh
set -euo pipefail
cd "$(dirname "$0")/.."
bin=target/release/biofacenet
cargo build --release --quiet --bin biofacenet --example score_decomposition
score=target/release/examples/score_decomposition
[ -f runs/default/model.safetensors ] || (time "$bin" train --out runs/default)
[ -f runs/calibrated/model.safetensors ] ||
  (time "$bin" train --config configs/calibrated.toml --out runs/calibrated)
for seed in 2026 2027; do
  d=runs/heldout_seed$seed
  [ -d "$d" ] || "$bin" simulate --out "$d" --count 120 --size 64 --seed $seed
done
calibrated=runs/heldout_seed2026_d65_canon40d
[ -d "$calibrated" ] || "$bin" simulate --out "$calibrated" --count 120 --size 64 --seed 2026 \
  --scene configs/scenes/fixed_d65_canon40d.toml
# One markdown row per evaluation: subsets all / I-II / III-IV / V-VI / PCA / database camera.
row() {
  python3 - "$1" "$2" <<'PY'
import json, sys
m = json.load(open(sys.argv[2]))
b = {s["subset"]: s for s in m["breakdown"]}
g = ["I-II", "III-IV", "V-VI"]
f = lambda v: f"{v:.3f}"
vis = lambda s: "—" if s.get("blood_visible_share") is None else f"{s['blood_visible_share']:.2f}"
print(f"| {sys.argv[1]} | {f(b['all']['fblood_r'])} | {f(b['all']['fblood_r_within'])} | "
      + " / ".join(f(b[k]['fblood_r_within']) for k in g) + " | "
      + " / ".join(f(b[k]['fblood_r']) for k in g) + " | "
      + f"{b['all']['fblood_affine_rmse']:.4f} | {b['all']['fblood_mae']:.4f} | "
      + f"{m['fmel_r']:.3f} | {m['psnr_db']:.1f} | " + " / ".join(vis(b[k]) for k in g) + " |")
PY
}
for pair in "default runs/heldout_seed2026" "default runs/heldout_seed2027" \
  "calibrated $calibrated"; do
  set -- $pair
  run=runs/$1
  tag=$(basename "$2")
  "$bin" evaluate --checkpoint "$run" --data "$2" --refine 0 --refine-scene 0 \
    > "$run/eval_encoder_$tag.json"
  start=$SECONDS
  "$bin" evaluate --checkpoint "$run" --data "$2" > "$run/eval_default_$tag.json"
  echo "$1 on $tag: evaluate on the default path took $((SECONDS - start)) s"
  start=$SECONDS
  "$bin" decompose --checkpoint "$run" --input "$2" --out "$run/decomposed_$tag" --force
  echo "$1 on $tag: decompose of 120 images took $((SECONDS - start)) s"
  "$score" "$run/decomposed_$tag" "$2" | tee "$run/decomposed_scores_$tag.tsv"
  row "$1, $tag, encoder alone" "$run/eval_encoder_$tag.json"
  row "$1, $tag, default path" "$run/eval_default_$tag.json"
done
"$bin" bench --only curves --checkpoint runs/calibrated --baseline runs/default --out runs/curves
