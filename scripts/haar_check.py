#!/usr/bin/env python3
"""Does OpenCV's Haar frontal-face detector find a face in frame 0 of each video, called as
rPPG-Toolbox's BaseLoader calls it (`CascadeClassifier(haarcascade_frontalface_default.xml)`,
`detectMultiScale(frame)` with its defaults, on the RGB frame)?

Usage: python3 scripts/haar_check.py VIDEO_DIR_OR_PNG...   (pip install opencv-python-headless)
A video folder is one `synthesize` or `dataset` writes (frames/000000.png) or any folder of
PNG frames; prints one line per video and exits 1 if any has no face."""
import os
import sys

import cv2


def first_frame(path):
    if os.path.isdir(path):
        frames = os.path.join(path, "frames")
        d = frames if os.path.isdir(frames) else path
        pngs = sorted(f for f in os.listdir(d) if f.endswith(".png"))
        if not pngs:
            raise SystemExit(f"{path}: no PNG frames")
        path = os.path.join(d, pngs[0])
    bgr = cv2.imread(path, cv2.IMREAD_COLOR)
    if bgr is None:
        raise SystemExit(f"{path}: not an image")
    return path, cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def main(paths):
    detector = cv2.CascadeClassifier(
        os.path.join(cv2.data.haarcascades, "haarcascade_frontalface_default.xml"))
    missed = 0
    for p in paths:
        name, rgb = first_frame(p)
        faces = detector.detectMultiScale(rgb)
        found = len(faces) > 0
        missed += not found
        boxes = " ".join(f"{x},{y},{w}x{h}" for x, y, w, h in faces)
        print(f"{'face' if found else 'NONE'}\t{name}\t{rgb.shape[1]}x{rgb.shape[0]}\t{boxes}")
    print(f"{len(paths) - missed} of {len(paths)} found")
    return 1 if missed else 0


if __name__ == "__main__":
    if len(sys.argv) < 2:
        raise SystemExit(__doc__)
    sys.exit(main(sys.argv[1:]))
