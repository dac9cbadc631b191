#!/usr/bin/env bash
# The light and camera search's knobs ([model.search] and refine_scene_steps) against error and
# time on a held-out set: for each setting, a copy of the run whose config differs only there,
# scored by `evaluate` (the run's other decode settings: 10 map steps after the fit).
#   scripts/search_knobs.sh [RUN] [DATA]
# KNOBS overrides the settings: ";"-separated "map_steps keep joint_steps stride scene_steps
# [tie]" (tie: [model.search] tie, the blood-level prior's share; the config's default when
# left out). The default settings are the README's knob table, measured with tie 0.
set -euo pipefail
cd "$(dirname "$0")/.."
run=${1:-runs/default}
data=${2:-runs/heldout_seed2026}
bin=target/release/biofacenet
cargo build --release --quiet --bin biofacenet
echo "| map_steps | keep | joint_steps | stride | scene steps | tie | fblood r | within | V–VI across / within | fmel r | PSNR dB | s (120 images) |"
echo "|---|---|---|---|---|---|---|---|---|---|---|---|"
IFS=';' read -r -a settings <<< "${KNOBS:-8 4 8 2 10 0;8 4 8 4 10 0;16 4 8 4 10 0;8 8 16 4 20 0;2 2 4 4 10 0}"
for knobs in "${settings[@]}"; do
  set -- $knobs
  tmp=$(mktemp -d)
  cp -r "$run/config.toml" "$run/best" "$run/checkpoint" "$tmp/"
  python3 - "$tmp/config.toml" "$@" <<'PY'
import re, sys
p, m, k, j, s, n = sys.argv[1:7]
tie = f"tie = {float(sys.argv[7])}\n" if len(sys.argv) > 7 else ""
t = open(p).read()
t = re.sub(r"(?m)^refine_scene_steps = .*$", f"refine_scene_steps = {n}", t)
t = re.sub(r"(?m)^refine_steps = .*$", "refine_steps = 10", t)
t = re.sub(r"(?m)^\[model\.search\]\n(?:[a-z_]+ = [^\n]*\n)*\n?", "", t)
assert "[train]" in t and "[model.search]" not in t
t = t.replace("[train]", f"[model.search]\nmap_steps = {m}\nkeep = {k}\njoint_steps = {j}\nstride = {s}\n{tie}\n[train]", 1)
open(p, "w").write(t)
PY
  start=$SECONDS
  "$bin" evaluate --checkpoint "$tmp" --data "$data" > "$tmp/eval.json"
  secs=$((SECONDS - start))
  python3 - "$tmp/eval.json" "$*" "$secs" <<'PY'
import json, sys
m = json.load(open(sys.argv[1]))
b = {s["subset"]: s for s in m["breakdown"]}
knobs = sys.argv[2].split()
knobs += ["default"] * (6 - len(knobs))
cols = " | ".join(knobs)
print(f"| {cols} | {b['all']['fblood_r']:.3f} | {b['all']['fblood_r_within']:.3f} | "
      f"{b['V-VI']['fblood_r']:.3f} / {b['V-VI']['fblood_r_within']:.3f} | {m['fmel_r']:.3f} | "
      f"{m['psnr_db']:.1f} | {sys.argv[3]} |")
PY
  rm -rf "$tmp"
done
