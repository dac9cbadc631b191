#!/usr/bin/env bash
# A network trained on real faces reading ours (issue 33): rPPG-Toolbox's released PhysNet
# weights, through `rppg evaluate` (the toolbox's preprocessing: one face box from the first
# frame enlarged 1.5×, 72 × 72 area-resized, DiffNormalized chunks of 128; and its
# post-processing: detrend λ 100, 0.6–3.3 Hz band-pass, periodogram), on
#   rendered/ — one simulated face of each Fitzpatrick type I–VI (the layered skin model, mesh
#               layout), rendered CLIP_S s with configs/video_face.toml (webcam exposure, noise,
#               8 bits, a ceiling light, smooth head motion) at SIZE px (default 256: the face
#               about 230 px high, as in the toolbox's 640 × 480 UBFC-rPPG and PURE videos;
#               video_face.toml's own 128 px is a thumbnail of that), each at its own synthetic HR;
#   anchored/ — with CHECKPOINT=RUN, the sample photo as a photo-anchored video re-toned to
#               each type (`synthesize --photo --skin-type`), 256 px.
# The weights are not shipped (Responsible AI Licence): WEIGHTS=DIR holds the toolbox's
# final_model_release/{PURE,UBFC-rPPG}_PhysNet_DiffNormalized.pth.
# CLIP_S: 60 s by default, as long as the toolbox's UBFC-rPPG and PURE videos, which it scores
# whole: its periodogram's bins are then 0.88 BPM apart (1.76 at 30 s).
# SPECULAR=1 adds the skin's highlights (`[render.specular]` at its defaults) to the rendered
# faces (anchored ones keep the photo's own).
# PHOTO=FILE (with its landmarks in PHOTO_LANDMARKS=CSV; default the sample photo's) anchors on
# another photo, e.g. one scripts/grey_dark.py made from the sample photo.
# Usage: WEIGHTS=DIR [CHECKPOINT=RUN] [CLIP_S=S] [SIZE=PX] [SPECULAR=1] [PHOTO=FILE] scripts/toolbox_physnet_check.sh [OUT]
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-runs/toolbox_check}
CLIP_S=${CLIP_S:-60}
PHOTO=${PHOTO:-data/samples/astronaut.png}
PHOTO_LANDMARKS=${PHOTO_LANDMARKS:-data/samples/astronaut_landmarks.csv}
: "${WEIGHTS:?WEIGHTS=DIR, the folder holding the rPPG-Toolbox PhysNet .pth files}"
BIN=target/release/biofacenet
cargo build --release --quiet
mkdir -p "$OUT"
SCENE="$OUT/video_face.toml"
sed "s/^size = 128$/size = ${SIZE:-256}/" configs/video_face.toml > "$SCENE"
if [ "${SPECULAR:-0}" = 1 ]; then printf '\n[render.specular]\n' >> "$SCENE"; fi
[ -d "$OUT/sim" ] || $BIN simulate --out "$OUT/sim" --count 6 --size 128 --seed 7 --layout mesh --preset layered > /dev/null
hrs=(58 66 74 83 95 108)
mkdir -p "$OUT/rendered"
for k in 0 1 2 3 4 5; do
  v="$OUT/rendered/sim_0000$k"
  [ -d "$v" ] || $BIN synthesize --truth "$OUT/sim/sim_0000$k" --ppg "synthetic:hr=${hrs[$k]},seed=$k" \
      --scene "$SCENE" --seconds "$CLIP_S" --seed $k --out "$v" > /dev/null
done
sets=(rendered)
if [ -n "${CHECKPOINT:-}" ]; then
  mkdir -p "$OUT/anchored"
  printf '[video]\nquantize_bits = 8\n[video.noise]\nfull_well_e = 10000\nread_e = 10\n[render]\nsize = 256\n[render.motion]\nstep_deg = 0.15\nmax_deg = 8.0\nstep_cm = 0.0\nmax_cm = 0.0\nsmooth_frames = 15.0\n' > "$OUT/anchored.toml"
  for k in 1 2 3 4 5 6; do
    v="$OUT/anchored/type$k"
    [ -d "$v" ] || $BIN synthesize --photo "$PHOTO" --landmarks "$PHOTO_LANDMARKS" \
        --checkpoint "$CHECKPOINT" --skin-type $k --ppg "synthetic:hr=${hrs[$((k - 1))]},seed=$k" \
        --scene "$OUT/anchored.toml" --seconds "$CLIP_S" --seed $k --out "$v" > /dev/null
  done
  sets+=(anchored)
fi
for set in "${sets[@]}"; do
  for w in PURE UBFC-rPPG; do
    echo "== $w PhysNet on $set/"
    $BIN rppg evaluate --checkpoint "$WEIGHTS/${w}_PhysNet_DiffNormalized.pth" --data "$OUT/$set" --split all \
        --baselines --cache "$OUT/cache" > "$OUT/${set}_$w.json"
    python3 - "$OUT/${set}_$w.json" <<'PY'
import json, sys
d = json.load(open(sys.argv[1]))
print("| video | type | label HR | PhysNet | POS | CHROM |")
print("|---|---|---|---|---|---|")
for v in d["videos"]:
    print(f"| {v['video'].rsplit('/', 1)[-1]} | {v.get('skin_type')} | {v['hr_label_bpm']:.1f} | "
          f"{v['hr_pred_bpm']:.1f} | {v['pos']['hr_pred_bpm']:.1f} | {v['chrom']['hr_pred_bpm']:.1f} |")
PY
  done
done
