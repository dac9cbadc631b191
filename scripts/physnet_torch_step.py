#!/usr/bin/env python3
"""PyTorch's CPU time for one PhysNet training step (forward, negative Pearson, backward, Adam)
beside ours (`examples/physnet_step`), in one run: the PyTorch twin of the speed line.

Usage: python3 scripts/physnet_torch_step.py [SIZE] [BATCH] [T] [STEPS]   (default 36 4 128 3)
"""
import json
import os
import subprocess
import sys
import time

import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from physnet_torch_check import PhysNet  # noqa: E402


def neg_pearson(p, y):
    p = p - p.mean(1, keepdim=True)
    y = y - y.mean(1, keepdim=True)
    r = (p * y).sum(1) / torch.sqrt((p * p).sum(1) * (y * y).sum(1) + 1e-12)
    return (1 - r).mean()


def main(size=36, batch=4, t=128, steps=3):
    torch.manual_seed(1)
    torch.set_num_threads(os.cpu_count())
    m = PhysNet()
    opt = torch.optim.Adam(m.parameters(), lr=1e-3)
    times = []
    for _ in range(steps):
        x = torch.randn(batch, 3, t, size, size)
        y = torch.randn(batch, t)
        s = time.perf_counter()
        loss = neg_pearson(m(x), y)
        opt.zero_grad()
        loss.backward()
        opt.step()
        times.append(time.perf_counter() - s)
    root = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
    out = subprocess.run([os.path.join(root, "target/release/examples/physnet_step"), str(size), str(batch), str(t), str(steps)],
                         check=True, capture_output=True, text=True).stdout
    ours = [float(line.split(": ")[1].split(" s")[0]) for line in out.splitlines() if line.startswith("step")]
    med = lambda v: sorted(v)[len(v) // 2]
    print(json.dumps({"size": size, "batch": batch, "frames": t, "steps": steps, "torch": torch.__version__,
                      "threads": torch.get_num_threads(), "pytorch_s": times, "ours_s": ours,
                      "median_ratio_ours_over_pytorch": med(ours) / med(times)}, indent=1))


if __name__ == "__main__":
    main(*(int(v) for v in sys.argv[1:]))
