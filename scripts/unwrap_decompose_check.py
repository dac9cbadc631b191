#!/usr/bin/env python3
"""The README's numbers for the unwrapped sample photo through `decompose` (optional; needs
numpy and Pillow; never run in CI):

    biofacenet unwrap --image data/samples/astronaut.png \
        --landmarks data/samples/astronaut_landmarks.csv --out data/bench/unwrap_astronaut
    biofacenet decompose --checkpoint runs/default \
        --input data/bench/unwrap_astronaut/albedo.png --out /tmp/astro_dec
    python3 scripts/unwrap_decompose_check.py data/bench/unwrap_astronaut/albedo.png /tmp/astro_dec

and the same with `decompose ... --exposure 3` (or 4) into another folder.

Prints the reconstruction's PSNR (linear RGB, 64², masked), the mean colours, and the mean
blood fraction on the forehead, cheeks and lips (UV boxes around the mesh's landmarks).
"""
import sys

import numpy as np
from PIL import Image


def lin(v):
    return np.where(v <= 0.04045, v / 12.92, ((v + 0.055) / 1.055) ** 2.4)


def main(albedo, dec):
    rgba = np.array(Image.open(albedo).convert("RGBA").resize((64, 64), Image.BILINEAR))
    x = rgba.astype(float) / 255
    m = x[..., 3] > 0.5
    r = np.array(Image.open(f"{dec}/albedo_recon.png").convert("RGB")).astype(float) / 255
    d = lin(x[..., :3])[m] - lin(r)[m]
    print(f"recon PSNR {-10 * np.log10((d ** 2).mean()):.1f} dB (linear, masked)")
    print("mean linear RGB in", lin(x[..., :3])[m].mean(0).round(2), "recon", lin(r)[m].mean(0).round(2))
    fb = np.load(f"{dec}/albedo_fblood.npy")

    def box(u0, u1, v0, v1):
        sl = (slice(int(v0 * 64), int(v1 * 64)), slice(int(u0 * 64), int(u1 * 64)))
        return fb[sl][m[sl]].mean()

    cheeks = (box(0.28, 0.36, 0.54, 0.60) + box(0.64, 0.72, 0.54, 0.60)) / 2
    print(f"fblood forehead {box(0.4, 0.6, 0.2, 0.3):.4f} cheeks {cheeks:.4f} lips {box(0.42, 0.58, 0.70, 0.74):.4f}")


if __name__ == "__main__":
    main(*sys.argv[1:3])
