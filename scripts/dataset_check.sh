#!/usr/bin/env bash
# Make configs/dataset_check.toml's 6 videos, read them back as rPPG-Toolbox's UBFC loader does
# (scripts/ubfc_check.py: frame counts, PPG lengths, frames identical to ours), and read each
# video's pulse with POS against its ground truth. Usage: scripts/dataset_check.sh [OUT]
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-runs/dataset_check}
BIN=target/release/biofacenet
cargo build --release --quiet
$BIN dataset --config configs/dataset_check.toml --out "$OUT" --force > "$OUT.summary.json"
python3 scripts/ubfc_check.py "$OUT"
echo "| subject | skin type | PPG | dataset.csv HR | POS clip HR | HR error (BPM) | waveform r |"
echo "|---|---|---|---|---|---|---|"
tail -n +2 "$OUT/dataset.csv" | while IFS=, read -r idx subject identity source type level hr ppg rest; do
  $BIN pulse --video "$OUT/videos/$subject" --gt "$OUT/videos/$subject/ppg.csv" --method pos |
    python3 -c "import json,sys; m=json.load(sys.stdin)['methods'][0]; e=m['metrics']; print(f\"| $subject | $type | $ppg | $hr | {m['clip_hr_bpm']:.2f} | {e['hr_mae_bpm']:.3f} | {e['waveform_pearson_r']:.3f} |\")"
done
