#!/usr/bin/env python3
"""Load a biofacenet safetensors export in Python and print its tensors.

    pip install safetensors numpy
    python3 scripts/load_safetensors.py runs/default/model.safetensors

Names follow PyTorch's state_dict convention (see src/learn/export.rs): Conv2d weights
[out, in, kh, kw], Linear weights [out, in], BatchNorm weight/bias/running_mean/running_var.
"""
import json
import sys

from safetensors import safe_open
from safetensors.numpy import load_file


def main(path: str) -> None:
    tensors = load_file(path)
    with safe_open(path, framework="numpy") as f:
        meta = f.metadata() or {}
    print(f"{path}: {len(tensors)} tensors, {sum(t.size for t in tensors.values())} values")
    for name in sorted(tensors):
        t = tensors[name]
        print(f"  {name:40s} {str(list(t.shape)):20s} {t.dtype}")
    assert tensors["light.fc2.weight"].shape[0] == 15, "light head: 15 outputs ([out, in] layout)"
    assert tensors["camera.fc2.weight"].shape[0] == 2, "camera head: 2 outputs"
    print("producer:", meta.get("producer"))
    print(json.dumps({"config_toml": meta.get("config_toml", "")[:200] + "..."}, indent=1))


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "runs/default/model.safetensors")
