#!/usr/bin/env bash
# Does the pulse survive every kind of video (issue 33)? POS and CHROM through `pulse` (30-s
# windows, each frame's own mask) against each video's ground truth, on one face of each
# Fitzpatrick type I–VI, 30 s at 30 fps, with head motion:
#   rendered — a simulated face (layered skin model, mesh layout) with configs/video_face.toml;
#   anchored — the sample photo re-toned to the type (`--photo --skin-type`), 256 px, ±8°;
#   driven   — the rendered video driven by another PPG (`--video`, its own landmarks).
# CHECKPOINT=RUN decomposes the photo and the driven videos' frame 0 (default runs/default).
# SPECULAR=1 adds the skin's highlights (`[render.specular]` at its defaults) to the rendered
# faces (anchored ones keep the photo's own).
# Usage: [CHECKPOINT=RUN] [SPECULAR=1] scripts/pulse_survives.sh [OUT]
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-runs/pulse_survives}
RUN=${CHECKPOINT:-runs/default}
BIN=target/release/biofacenet
cargo build --release --quiet
mkdir -p "$OUT"/{rendered,anchored,driven}
SCENE=configs/video_face.toml
if [ "${SPECULAR:-0}" = 1 ]; then
  SCENE="$OUT/video_face_specular.toml"
  { cat configs/video_face.toml; printf '\n[render.specular]\n'; } > "$SCENE"
fi
[ -d "$OUT/sim" ] || $BIN simulate --out "$OUT/sim" --count 6 --size 128 --seed 7 --layout mesh --preset layered > /dev/null
printf '[video]\nquantize_bits = 8\n[video.noise]\nfull_well_e = 10000\nread_e = 10\n[render]\nsize = 256\n[render.motion]\nstep_deg = 0.15\nmax_deg = 8.0\nstep_cm = 0.0\nmax_cm = 0.0\nsmooth_frames = 15.0\n' > "$OUT/anchored.toml"
hrs=(58 66 74 83 95 108)
new=(92 51 117 64 72 81)
for k in 0 1 2 3 4 5; do
  t=$((k + 1))
  r="$OUT/rendered/type$t"; a="$OUT/anchored/type$t"; d="$OUT/driven/type$t"
  [ -d "$r" ] || $BIN synthesize --truth "$OUT/sim/sim_0000$k" --ppg "synthetic:hr=${hrs[$k]},seed=$k" \
      --scene "$SCENE" --seconds 30 --seed $k --write-landmarks --out "$r" > /dev/null
  [ -d "$a" ] || $BIN synthesize --photo data/samples/astronaut.png --landmarks data/samples/astronaut_landmarks.csv \
      --checkpoint "$RUN" --skin-type $t --ppg "synthetic:hr=${hrs[$k]},seed=$k" \
      --scene "$OUT/anchored.toml" --seconds 30 --seed $k --out "$a" > /dev/null
  [ -d "$d" ] || $BIN synthesize --video "$r" --landmarks "$r/landmarks" --checkpoint "$RUN" \
      --ppg "synthetic:hr=${new[$k]},seed=$((k + 10))" --seed $k --out "$d" > /dev/null
done
echo "| video | type | method | HR MAE (BPM) | \|r\| | \|r\| with the removed PPG |"
echo "|---|---|---|---|---|---|"
for set in rendered anchored driven; do
  for t in 1 2 3 4 5 6; do
    v="$OUT/$set/type$t"
    for m in pos chrom; do
      read -r mae r <<< "$($BIN pulse --video "$v" --method $m --gt "$v/ppg.csv" | python3 -c "
import json, sys
m = json.load(sys.stdin)['methods'][0]['metrics']
print(f\"{m['hr_mae_bpm']:.2f} {abs(m['waveform_pearson_r']):.3f}\")")"
      removed="—"
      if [ $set = driven ]; then
        removed=$($BIN pulse --video "$v" --method $m --gt "$OUT/rendered/type$t/ppg.csv" | python3 -c "
import json, sys
print(f\"{abs(json.load(sys.stdin)['methods'][0]['metrics']['waveform_pearson_r']):.3f}\")")
      fi
      echo "| $set | $t | $m | $mae | $r | $removed |"
    done
  done
done
