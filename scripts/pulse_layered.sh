#!/usr/bin/env bash
# The README's "POS on layered skin against video size" table: one `layered` albedo per
# Fitzpatrick type (seed 2027, as `bench --only pulse`), 70 s unexposed videos
# (configs/video_noise.toml: shot + read noise, 8-bit, no exposure gain; synthesize seed = the
# type's index, as the bench) from both shipped recordings, at $SIZE px (default 512), scored
# by `pulse --method all` against the ground truth, at the layered default depth (0.015) or
# $DEPTH. Prints one line per video, with the pulse's colour signature in the frames (sRGB, as
# stored; `pulse`'s `signature`, signed to green, and its angle to [0.33, 0.77, 0.53]):
#   SIZE type T RECORDING  pos MAE r R snr SNR  chrom ...  green ...  signature [R, G, B] A deg
#   scripts/pulse_layered.sh       # or SIZE=256 TYPES="5 6" DEPTH=0.05 scripts/pulse_layered.sh
set -euo pipefail
cd "$(dirname "$0")/.."
bin=target/release/biofacenet
cargo build --release --quiet --bin biofacenet
size=${SIZE:-512}
work=runs/pulse_layered_$size
"$bin" simulate --out "$work/sim" --count 6 --size "$size" --seed 2027 --preset layered --force 2>/dev/null
for t in ${TYPES:-1 2 3 4 5 6}; do
  id=$((t - 1))
  for rec in heartpy_data2_117hz heartpy_data3_100hz; do
    out="$work/v_${t}_$rec"
    "$bin" synthesize --truth "$work/sim/sim_0000$id" --ppg "data/ppg/$rec.csv" \
      --scene configs/video_noise.toml --seed "$id" --seconds 70 --out "$out" --npy --no-png --force \
      ${DEPTH:+--depth "$DEPTH"} >/dev/null
    "$bin" pulse --video "$out/video.npy" --mask "$out/mask.png" --method all --gt "$out/ppg.csv" |
      python3 -c "
import json, sys
d = json.load(sys.stdin)
sig = d['signature']
print('$size type $t $rec${DEPTH:+ depth $DEPTH}', '  '.join('%s %.2f r %.2f snr %.1f' % (m['method'], m['metrics']['hr_mae_bpm'],
      m['metrics']['waveform_pearson_r'], m['metrics']['snr_db_mean']) for m in d['methods']),
      '  signature [%s] %.1f deg' % (', '.join('%.2f' % u for u in sig['unit']), sig['angle_deg']) if sig else '', flush=True)"
    rm -rf "$out"
  done
done
