#!/usr/bin/env bash
# OpenCV's Haar frontal-face detector (scripts/haar_check.py, as rPPG-Toolbox calls it) on frame
# 0 of one simulated face of each Fitzpatrick type, in eight framings: configs/video_face.toml
# at size 128 or 256, fill 0.9 or 0.6, a background of 0.05 or 0.18 grey (frame-metered); for
# the paper and the layered skin models. Prints the types found per framing. SPECULAR=1 adds the
# skin's surface highlights (`[render.specular]` at its defaults). SEED=N draws other faces
# (default 7); SH=PRESET another light (default video_face.toml's `room`).
# Usage: [SPECULAR=1] [SEED=N] [SH=PRESET] scripts/haar_grid.sh [OUT]   (needs opencv-python-headless<5 and numpy)
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-runs/haar_grid}
BIN=target/release/biofacenet
cargo build --release --quiet
mkdir -p "$OUT"
roman=(I II III IV V VI)
echo "| skin model | size, fill, background | types found |"
echo "|---|---|---|"
for preset in paper layered; do
  [ -d "$OUT/sim_$preset" ] || $BIN simulate --out "$OUT/sim_$preset" --count 6 --size 128 --seed "${SEED:-7}" \
      --layout mesh --preset $preset > /dev/null
  for size in 128 256; do for fill in 0.9 0.6; do for bg in 0.05 0.18; do
    name="${preset}_s${size}_f${fill}_b${bg}"
    sed "s/^size = 128/size = $size/; s/^fill = 0.9 .*/fill = $fill/; s/^background = .*/background = [$bg, $bg, $bg]/; s/^sh = .*/sh = \"${SH:-room}\"/" \
        configs/video_face.toml > "$OUT/$name.toml"
    if [ "${SPECULAR:-0}" = 1 ]; then printf '\n[render.specular]\n' >> "$OUT/$name.toml"; fi
    found=""
    for k in 0 1 2 3 4 5; do
      v="$OUT/${name}_$k"
      [ -d "$v" ] || $BIN synthesize --truth "$OUT/sim_$preset/sim_0000$k" --ppg synthetic:hr=70 \
          --scene "$OUT/$name.toml" --seconds 0.1 --out "$v" > /dev/null
      if python3 scripts/haar_check.py "$v" > /dev/null; then found="$found ${roman[$k]}"; fi
    done
    echo "| $preset | $size, $fill, $bg | ${found:- none} |"
  done; done; done
done
