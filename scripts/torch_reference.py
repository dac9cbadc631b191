#!/usr/bin/env python3
"""The biofacenet encoder in PyTorch, for a step-time ratio against burn on the same machine.

Optional for users, never run in CI. Same architecture as src/learn/model.rs: a U-Net of
(3x3 conv -> BatchNorm -> ReLU) x 2 blocks, 2x2 max pooling, bilinear upsampling
(align_corners=False) with skip concatenation, a 1x1 output conv to the fmel/fblood maps, and
two fully connected heads (light: 15, camera: 2) on the global-average-pooled bottleneck.

The step is encoder-only (the physics decoder is not reimplemented here): loss =
mean(maps^2) + mean(light^2) + mean(camera^2), Adam lr 1e-3, batch 16, 64x64 inputs, the same
loss as `biofacenet bench --only encoder-step`. Prints the median step time per model size.

    pip install torch
    python3 scripts/torch_reference.py [--threads 2] [--steps 6]
"""
import argparse
import statistics
import time

import torch
from torch import nn
import torch.nn.functional as F


class DoubleConv(nn.Module):
    def __init__(self, i, o):
        super().__init__()
        self.conv1 = nn.Conv2d(i, o, 3, padding=1)
        self.norm1 = nn.BatchNorm2d(o)
        self.conv2 = nn.Conv2d(o, o, 3, padding=1)
        self.norm2 = nn.BatchNorm2d(o)

    def forward(self, x):
        x = F.relu(self.norm1(self.conv1(x)))
        return F.relu(self.norm2(self.conv2(x)))


class Head(nn.Module):
    def __init__(self, i, h, o):
        super().__init__()
        self.fc1 = nn.Linear(i, h)
        self.fc2 = nn.Linear(h, o)

    def forward(self, x):
        return self.fc2(F.relu(self.fc1(x)))


class UNet(nn.Module):
    def __init__(self, filters, head_hidden, maps=2):
        super().__init__()
        f = filters
        self.down = nn.ModuleList(DoubleConv(3 if l == 0 else f[l - 1], f[l]) for l in range(len(f)))
        self.up = nn.ModuleList(DoubleConv(f[l + 1] + f[l], f[l]) for l in reversed(range(len(f) - 1)))
        self.out = nn.Conv2d(f[0], maps, 1)
        self.light = Head(f[-1], head_hidden, 15)
        self.camera = Head(f[-1], head_hidden, 2)

    def forward(self, x):
        skips = []
        h = x
        for l, block in enumerate(self.down):
            if l > 0:
                h = F.max_pool2d(h, 2, 2)
            h = block(h)
            skips.append(h)
        skips.pop()
        pooled = h.mean(dim=(2, 3))
        for block in self.up:
            skip = skips.pop()
            h = F.interpolate(h, size=skip.shape[2:], mode="bilinear", align_corners=False)
            h = block(torch.cat([h, skip], 1))
        return self.out(h), self.light(pooled), self.camera(pooled)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--steps", type=int, default=6)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(1)
    x = torch.rand(16, 3, 64, 64)
    for name, filters, hidden in [("default", [16, 32, 64], 64), ("paper", [32, 64, 128, 256, 512], 256)]:
        model = UNet(filters, hidden)
        opt = torch.optim.Adam(model.parameters(), lr=1e-3)
        times = []
        for _ in range(args.steps + 1):
            t = time.perf_counter()
            maps, light, cam = model(x)
            loss = maps.pow(2).mean() + light.pow(2).mean() + cam.pow(2).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
            times.append((time.perf_counter() - t) * 1e3)
        times.pop(0)  # warm-up
        params = sum(p.numel() for p in model.parameters())
        print(f"{name}: {params} parameters, median {statistics.median(times):.1f} ms/step "
              f"(torch {torch.__version__}, {args.threads} threads)")


if __name__ == "__main__":
    main()
