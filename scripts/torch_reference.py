#!/usr/bin/env python3
"""The biofacenet encoder in PyTorch, for a step-time ratio against burn on the same machine.

Optional for users, never run in CI. Same architecture as src/learn/model.rs: a U-Net of
(3x3 conv -> BatchNorm -> ReLU) x 2 blocks, 2x2 max pooling, bilinear upsampling
(align_corners=False) with skip concatenation, a 1x1 output conv to the fmel/fblood maps, and
two fully connected heads (light: 15, camera: 2) on the global-average-pooled bottleneck.

The step is encoder-only (the physics decoder is not reimplemented here): loss =
mean(maps^2) + mean(light^2) + mean(camera^2), Adam lr 1e-3, batch 16, 64x64 inputs, the same
loss as `biofacenet bench --only encoder-step`. Prints the median step time per model size.

    pip install torch safetensors numpy
    python3 scripts/torch_reference.py [--threads 2] [--steps 6]     # ms per step
    python3 scripts/torch_reference.py --ops                          # bench --only encoder-ops's table
    python3 scripts/torch_reference.py --profile                      # torch.profiler, top operations
    python3 scripts/torch_reference.py --load runs/NAME/model.safetensors --reference DIR

`--load` builds the PyTorch twin of an exported encoder from the export's config (U-Net, heads,
per-pixel branch with FiLM, linear or log input), loads it with strict names, runs it in
inference mode on DIR/input.npy and compares with the burn encoder's outputs there
(`cargo run --release --example encoder_reference -- RUN IMAGE DIR`); exit status 1 over 1e-4.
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


class PixelBranch(nn.Module):
    """src/learn/model.rs::PixelBranch: optical density -> 1x1 conv -> FiLM -> ReLU -> 1x1 conv
    -> ReLU -> 1x1 conv to the two map logits."""

    def __init__(self, hidden, cond):
        super().__init__()
        self.conv1 = nn.Conv2d(3, hidden, 1)
        self.conv2 = nn.Conv2d(hidden, hidden, 1)
        self.conv3 = nn.Conv2d(hidden, 2, 1)
        self.film = nn.Linear(cond, 2 * hidden) if cond > 0 else None

    def forward(self, x, cond):
        h = self.conv1(-torch.log(x.clamp_min(1e-4)))
        if self.film is not None and cond is not None:
            n, p = h.shape[0], h.shape[1]
            code = self.film(cond)
            gamma, beta = code[:, :p].reshape(n, p, 1, 1), code[:, p:].reshape(n, p, 1, 1)
            h = h + h * gamma + beta
        return self.conv3(F.relu(self.conv2(F.relu(h))))


class UNet(nn.Module):
    def __init__(self, filters, head_hidden, maps=2, light=True, camera=True, pixel_hidden=0,
                 log_input=False, upsample="bilinear"):
        super().__init__()
        f = filters
        t = upsample == "transposed"
        self.down = nn.ModuleList(DoubleConv(3 if l == 0 else f[l - 1], f[l]) for l in range(len(f)))
        self.up = nn.ModuleList(DoubleConv((2 * f[l]) if t else (f[l + 1] + f[l]), f[l])
                                for l in reversed(range(len(f) - 1)))
        # model.upsample = "transposed": 2x2 stride-2 transposed convolutions to the skip's channels.
        self.upsample = nn.ModuleList(nn.ConvTranspose2d(f[l + 1], f[l], 2, stride=2)
                                      for l in reversed(range(len(f) - 1))) if t else None
        self.out = nn.Conv2d(f[0], maps, 1)
        self.light = Head(f[-1], head_hidden, 15) if light else None
        self.camera = Head(f[-1], head_hidden, 2) if camera else None
        cond = 15 * light + 2 * camera
        self.pixel = PixelBranch(pixel_hidden, cond) if pixel_hidden > 0 else None
        self.log_input = log_input

    def forward(self, x):
        skips = []
        pixel_input = x
        h = torch.log(x.clamp_min(1e-4)) if self.log_input else x
        for l, block in enumerate(self.down):
            if l > 0:
                h = F.max_pool2d(h, 2, 2)
            h = block(h)
            skips.append(h)
        skips.pop()
        pooled = h.mean(dim=(2, 3))
        for i, block in enumerate(self.up):
            skip = skips.pop()
            if self.upsample is not None:
                h = self.upsample[i](h)
            else:
                h = F.interpolate(h, size=skip.shape[2:], mode="bilinear", align_corners=False)
            h = block(torch.cat([h, skip], 1))
        maps = self.out(h)
        light = self.light(pooled) if self.light is not None else None
        camera = self.camera(pooled) if self.camera is not None else None
        if self.pixel is not None:
            parts = [t for t in (light, camera) if t is not None]
            add = self.pixel(pixel_input, torch.cat(parts, 1) if parts else None)
            if maps.shape[1] > 2:
                add = torch.cat([add, add.new_zeros(add.shape[0], maps.shape[1] - 2, *add.shape[2:])], 1)
            maps = maps + add
        return maps, light, camera


def load(path, reference):
    """The PyTorch twin of an exported encoder: built from the export's own config, loaded
    with strict names, run in inference mode on the input `examples/encoder_reference.rs`
    fed the burn encoder; the largest difference from burn's outputs, per output."""
    import tomllib

    import numpy as np
    from safetensors import safe_open
    from safetensors.torch import load_file

    with safe_open(path, framework="pt") as f:
        cfg = tomllib.loads(f.metadata()["config_toml"])
    state = load_file(path)
    m = cfg["model"]
    model = UNet(m["filters"], m["head_hidden"],
                 maps=4 if cfg["scene"].get("kind") == "photo" else 2,
                 light="light.fc1.weight" in state, camera="camera.fc1.weight" in state,
                 pixel_hidden=m.get("pixel_hidden", 0), log_input=m.get("input") == "log",
                 upsample=m.get("upsample", "bilinear"))
    missing, unexpected = model.load_state_dict(state, strict=False)
    # BatchNorm's num_batches_tracked is PyTorch's own counter, not in the export.
    missing = [k for k in missing if not k.endswith("num_batches_tracked")]
    if missing or unexpected:
        raise SystemExit(f"{path}: missing {missing}, unexpected {unexpected}")
    model.eval()
    x = torch.from_numpy(np.load(f"{reference}/input.npy"))
    with torch.no_grad():
        maps, light, camera = model(x)
    worst = 0.0
    for name, out in [("maps", maps), ("light", light), ("camera", camera)]:
        if out is None:
            continue
        want = torch.from_numpy(np.load(f"{reference}/{name}.npy"))
        diff = (out - want).abs().max().item()
        worst = max(worst, diff)
        print(f"{name}: shape {list(out.shape)}, max |PyTorch - burn| = {diff:.2e} "
              f"(values up to {want.abs().max().item():.3g})")
    print(f"{path}: {sum(t.numel() for t in state.values())} values loaded; "
          f"worst difference {worst:.2e} ({'within' if worst <= 1e-4 else 'OVER'} 1e-4)")
    return 0 if worst <= 1e-4 else 1


BATCH, SIZE = 16, 64
MODELS = [("default", [16, 32, 64], 64, "bilinear"), ("default, transposed up", [16, 32, 64], 64, "transposed"),
          ("paper", [32, 64, 128, 256, 512], 256, "bilinear")]


def ops_of(filters, hidden, upsample="bilinear"):
    """The U-Net's operations in forward order, with their shapes (src/bench/ops.rs::ops_of)."""
    f, ops, size = filters, [], SIZE
    t = upsample == "transposed"

    def double(i, o, s):
        for a, b in [(i, o), (o, o)]:
            ops.extend([("conv 3×3", a, b, s), ("BatchNorm (train) + ReLU", b, s)])

    for l in range(len(f)):
        if l > 0:
            ops.append(("max pool 2×2", f[l - 1], size))
            size //= 2
        double(3 if l == 0 else f[l - 1], f[l], size)
    ops.append(("mean pool + FC heads", f[-1], size, hidden))
    for l in reversed(range(len(f) - 1)):
        up = f[l] if t else f[l + 1]
        ops.append(("transposed conv 2×2 ×2", f[l + 1], f[l], size) if t else ("bilinear upsample ×2", f[l + 1], size))
        size *= 2
        ops.append(("concatenate", up, f[l], size))
        double(up + f[l], f[l], size)
    ops.append(("conv 1×1", f[0], 2, size))
    return ops


def op_runner(op):
    """A module-and-input closure for one operation; built before the clock starts."""
    kind = op[0]
    inp = lambda c, s: torch.rand(BATCH, c, s, s).mul(2).sub(1).requires_grad_()
    if kind in ("conv 3×3", "conv 1×1"):
        _, i, o, s = op
        k = 3 if kind == "conv 3×3" else 1
        m, x = nn.Conv2d(i, o, k, padding=k // 2), inp(i, s)
        return lambda: m(x).sum()
    if kind == "BatchNorm (train) + ReLU":
        m, x = nn.BatchNorm2d(op[1]).train(), inp(op[1], op[2])
        return lambda: F.relu(m(x)).sum()
    if kind == "max pool 2×2":
        x = inp(op[1], op[2])
        return lambda: F.max_pool2d(x, 2, 2).sum()
    if kind == "bilinear upsample ×2":
        x, s = inp(op[1], op[2]), op[2]
        return lambda: F.interpolate(x, size=(2 * s, 2 * s), mode="bilinear", align_corners=False).sum()
    if kind == "transposed conv 2×2 ×2":
        _, i, o, s = op
        m, x = nn.ConvTranspose2d(i, o, 2, stride=2), inp(i, s)
        return lambda: m(x).sum()
    if kind == "concatenate":
        a, b = inp(op[1], op[3]), inp(op[2], op[3])
        return lambda: torch.cat([a, b], 1).sum()
    _, c, s, h = op
    x, light, camera = inp(c, s), Head(c, h, 15), Head(c, h, 2)

    def heads():
        pooled = x.mean(dim=(2, 3))
        return light(pooled).sum() + camera(pooled).sum()
    return heads


def step_phases(model, x, reps):
    """Median forward, backward and optimiser ms of the encoder step."""
    opt = torch.optim.Adam(model.parameters(), lr=1e-3)
    times = [[], [], []]
    for rep in range(reps + 1):
        t0 = time.perf_counter()
        maps, light, cam = model(x)
        loss = maps.pow(2).mean() + light.pow(2).mean() + cam.pow(2).mean()
        t1 = time.perf_counter()
        opt.zero_grad()
        loss.backward()
        t2 = time.perf_counter()
        opt.step()
        t3 = time.perf_counter()
        if rep > 0:
            for v, ms in zip(times, [t1 - t0, t2 - t1, t3 - t2]):
                v.append(ms * 1e3)
    return [statistics.median(v) for v in times]


def ops_table(reps):
    """The same table as `biofacenet bench --only encoder-ops`, in PyTorch."""
    print("| model | operation | uses | forward ms | backward ms |\n|---|---|---|---|---|")
    x = torch.rand(BATCH, 3, SIZE, SIZE)
    for name, filters, hidden, up in MODELS:
        f, b, o = step_phases(UNet(filters, hidden, upsample=up), x, reps)
        print(f"| {name} | step: forward | 1 | {f:.1f} | 0.0 |")
        print(f"| {name} | step: backward | 1 | 0.0 | {b:.1f} |")
        print(f"| {name} | step: optimiser | 1 | {o:.1f} | 0.0 |")
        ops = ops_of(filters, hidden, up)
        kinds = list(dict.fromkeys(op[0] for op in ops))
        for kind in kinds:
            fwd = bwd = 0.0
            count = 0
            for op in (op for op in ops if op[0] == kind):
                run = op_runner(op)
                fs, bs = [], []
                for rep in range(reps + 1):
                    t0 = time.perf_counter()
                    y = run()
                    t1 = time.perf_counter()
                    y.backward()
                    t2 = time.perf_counter()
                    if rep > 0:
                        fs.append((t1 - t0) * 1e3)
                        bs.append((t2 - t1) * 1e3)
                fwd += statistics.median(fs)
                bwd += statistics.median(bs)
                count += 1
            print(f"| {name} | {kind} | {count} | {fwd:.1f} | {bwd:.1f} |")


def profile(steps):
    """torch.profiler's self CPU time per aten operation over `steps` encoder steps."""
    from torch.profiler import ProfilerActivity, profile as prof
    x = torch.rand(BATCH, 3, SIZE, SIZE)
    for name, filters, hidden, up in MODELS:
        model = UNet(filters, hidden, upsample=up)
        opt = torch.optim.Adam(model.parameters(), lr=1e-3)
        step_phases(model, x, 1)  # warm-up
        with prof(activities=[ProfilerActivity.CPU]) as p:
            for _ in range(steps):
                maps, light, cam = model(x)
                loss = maps.pow(2).mean() + light.pow(2).mean() + cam.pow(2).mean()
                opt.zero_grad()
                loss.backward()
                opt.step()
        print(f"## {name}: self CPU ms per step, top operations")
        print("| operation | calls per step | self ms per step |\n|---|---|---|")
        rows = sorted(p.key_averages(), key=lambda e: -e.self_cpu_time_total)
        for e in rows[:14]:
            print(f"| {e.key} | {e.count / steps:.0f} | {e.self_cpu_time_total / 1e3 / steps:.1f} |")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--steps", type=int, default=6)
    ap.add_argument("--ops", action="store_true", help="the per-operation table (bench --only encoder-ops)")
    ap.add_argument("--profile", action="store_true", help="torch.profiler's top operations per step")
    ap.add_argument("--load", help="an exported model.safetensors: build its PyTorch twin and compare")
    ap.add_argument("--reference", default="runs/encoder_reference",
                    help="with --load: the folder examples/encoder_reference.rs wrote")
    args = ap.parse_args()
    if args.load:
        raise SystemExit(load(args.load, args.reference))
    torch.set_num_threads(args.threads)
    torch.manual_seed(1)
    if args.ops:
        return ops_table(args.steps)
    if args.profile:
        return profile(args.steps)
    x = torch.rand(BATCH, 3, SIZE, SIZE)
    for name, filters, hidden, up in MODELS:
        model = UNet(filters, hidden, upsample=up)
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
