#!/usr/bin/env python3
"""Check our PhysNet against PyTorch on rPPG-Toolbox's released weights.

Builds PhysNet_padding_Encoder_Decoder_MAX in PyTorch from its published description (the
layer list in src/rppg/model.rs's doc), loads a toolbox state dict you bring (the toolbox keeps
them in final_model_release/, e.g. PURE_PhysNet_DiffNormalized.pth; Responsible AI Licence:
never shipped here), runs it in eval mode on a seeded DiffNormalized-like clip, runs
`biofacenet rppg predict --checkpoint WEIGHTS` on the same clip, and prints the largest
absolute difference. Exit 0 when it is <= 1e-4.

Usage: python3 scripts/physnet_torch_check.py WEIGHTS.pth [FRAMES] [SIZE]   (needs torch, numpy)
"""
import json
import os
import subprocess
import sys
import tempfile

import numpy as np
import torch
from torch import nn


def block(cin, cout, k, pad):
    return nn.Sequential(nn.Conv3d(cin, cout, k, stride=1, padding=pad), nn.BatchNorm3d(cout), nn.ReLU(inplace=True))


def up():
    return nn.Sequential(nn.ConvTranspose3d(64, 64, [4, 1, 1], stride=[2, 1, 1], padding=[1, 0, 0]), nn.BatchNorm3d(64), nn.ELU())


class PhysNet(nn.Module):
    def __init__(self):
        super().__init__()
        self.ConvBlock1 = block(3, 16, [1, 5, 5], [0, 2, 2])
        self.ConvBlock2 = block(16, 32, [3, 3, 3], 1)
        self.ConvBlock3 = block(32, 64, [3, 3, 3], 1)
        for i in range(4, 10):
            setattr(self, f"ConvBlock{i}", block(64, 64, [3, 3, 3], 1))
        self.upsample = up()
        self.upsample2 = up()
        self.ConvBlock10 = nn.Conv3d(64, 1, [1, 1, 1], stride=1, padding=0)
        self.spa = nn.MaxPool3d((1, 2, 2), stride=(1, 2, 2))
        self.spatem = nn.MaxPool3d((2, 2, 2), stride=2)

    def forward(self, x):
        t = x.shape[2]
        x = self.spa(self.ConvBlock1(x))
        x = self.spatem(self.ConvBlock3(self.ConvBlock2(x)))
        x = self.spatem(self.ConvBlock5(self.ConvBlock4(x)))
        x = self.spa(self.ConvBlock7(self.ConvBlock6(x)))
        x = self.ConvBlock9(self.ConvBlock8(x))
        x = self.upsample2(self.upsample(x))
        x = nn.functional.adaptive_avg_pool3d(x, (t, 1, 1))
        return self.ConvBlock10(x).view(-1, t)


def main(weights, frames=128, size=72):
    sd = torch.load(weights, map_location="cpu")
    sd = {k.removeprefix("module."): v for k, v in sd.items()}
    m = PhysNet()
    missing, unexpected = m.load_state_dict(sd, strict=True), None
    m.eval()
    params = sum(p.numel() for p in m.parameters())
    rng = np.random.default_rng(7)
    x = rng.standard_normal((1, 3, frames, size, size)).astype(np.float32)
    with torch.no_grad():
        ref = m(torch.from_numpy(x)).numpy()
    root = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
    binary = os.path.join(root, "target", "release", "biofacenet")
    with tempfile.TemporaryDirectory() as d:
        np.save(os.path.join(d, "clip.npy"), x)
        subprocess.run([binary, "rppg", "predict", "--checkpoint", weights, "--input",
                        os.path.join(d, "clip.npy"), "--out", os.path.join(d, "ours.npy")],
                       check=True, stdout=subprocess.DEVNULL)
        ours = np.load(os.path.join(d, "ours.npy"))
    diff = float(np.max(np.abs(ours - ref)))
    print(json.dumps({"weights": os.path.basename(weights), "parameters": params, "clip": list(x.shape),
                      "max_abs_diff": diff, "max_abs_output": float(np.max(np.abs(ref))),
                      "torch": torch.__version__}, indent=1))
    return 0 if diff <= 1e-4 else 1


if __name__ == "__main__":
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    a = sys.argv[1:]
    sys.exit(main(a[0], *(int(v) for v in a[1:])))
