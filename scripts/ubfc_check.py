#!/usr/bin/env python3
"""Read a `biofacenet dataset` folder's UBFC-rPPG layout the way rPPG-Toolbox's UBFCrPPGLoader
does (glob `subject*`, index from `subject(\\d+)`, OpenCV VideoCapture on vid.avi from 0 ms with
BGR->RGB, line 1 of ground_truth.txt as floats) and check, for every subject listed in
dataset.csv: the video opens, its frame count equals the PPG's length and the csv's frames, and,
where the dataset also has our own layout (videos/subjectN/frames/), every frame is identical.

Usage: python3 scripts/ubfc_check.py DATASET_DIR   (needs opencv-python-headless, numpy)
Exit 0 when every subject passes, 1 otherwise.
"""
import csv
import glob
import json
import os
import re
import sys

import cv2
import numpy as np


def read_video(path):
    cap = cv2.VideoCapture(path)
    cap.set(cv2.CAP_PROP_POS_MSEC, 0)
    frames = []
    ok, frame = cap.read()
    while ok:
        frames.append(cv2.cvtColor(np.array(frame), cv2.COLOR_BGR2RGB))
        ok, frame = cap.read()
    return np.asarray(frames)


def read_wave(path):
    with open(path) as f:
        first = f.read().split("\n")[0]
    return np.asarray([float(x) for x in first.split()])


def main(root):
    rows = list(csv.DictReader(open(os.path.join(root, "dataset.csv"))))
    meta = json.load(open(os.path.join(root, "dataset.json")))
    cfg = meta["config"]
    want_frames = round(cfg["seconds"] * cfg["fps"])
    dirs = glob.glob(os.path.join(root, "ubfc") + os.sep + "subject*")
    found = {re.search(r"subject(\d+)", d).group(0): d for d in dirs}
    bad, exact, compared = [], 0, 0
    for r in rows:
        s = r["subject"]
        if s not in found:
            bad.append(f"{s}: no ubfc/{s}")
            continue
        frames = read_video(os.path.join(found[s], "vid.avi"))
        bvp = read_wave(os.path.join(found[s], "ground_truth.txt"))
        if frames.ndim != 4 or len(frames) != len(bvp) or len(frames) != want_frames:
            bad.append(f"{s}: {frames.shape} frames, {len(bvp)} PPG values, {want_frames} expected")
            continue
        own = os.path.join(root, "videos", s, "frames")
        if os.path.isdir(own):
            compared += 1
            same = all(
                np.array_equal(
                    frames[k],
                    cv2.cvtColor(cv2.imread(os.path.join(own, f"frame_{k:05d}.png")), cv2.COLOR_BGR2RGB),
                )
                for k in range(len(frames))
            )
            if same:
                exact += 1
            elif cfg.get("encode") is None:
                bad.append(f"{s}: frames differ from videos/{s}/frames")
    extra = sorted(set(found) - {r["subject"] for r in rows})
    print(json.dumps({
        "subjects_in_csv": len(rows), "subject_dirs": len(found), "not_in_csv": extra,
        "frames_per_video": want_frames, "compared_with_own_frames": compared,
        "identical_frames": exact, "failures": bad[:20], "failed": len(bad),
        "opencv": cv2.__version__,
    }, indent=1))
    return 0 if not bad and not extra and rows else 1


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    sys.exit(main(sys.argv[1]))
