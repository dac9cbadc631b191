#!/usr/bin/env python3
"""A copy of a photo with its dark regions (mean 8-bit value under 60: black clothing, deep
shadow) blended 70 % toward mid grey (110), for checking how a network reads a crop without
them (docs/video.md, "A network trained on real faces reading ours"). The face's skin is far
brighter than 60, so the landmarks stay valid.

Usage: python3 scripts/grey_dark.py IN.png OUT.png   (pip install opencv-python-headless numpy)"""
import sys

import cv2
import numpy as np


def main(src, dst):
    img = cv2.imread(src, cv2.IMREAD_COLOR)
    if img is None:
        raise SystemExit(f"{src}: not an image")
    x = img.astype(np.float64)
    dark = x.mean(axis=-1) < 60
    x[dark] = 0.3 * x[dark] + 0.7 * 110.0
    if not cv2.imwrite(dst, np.clip(np.round(x), 0, 255).astype(np.uint8)):
        raise SystemExit(f"{dst}: could not write")
    print(f"{dst}: {100 * dark.mean():.1f} % of the pixels greyed")


if __name__ == "__main__":
    if len(sys.argv) != 3:
        raise SystemExit(__doc__)
    main(sys.argv[1], sys.argv[2])
