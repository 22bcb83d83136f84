#!/usr/bin/python3
"""MetaMorph's policy against its PyTorch re-implementation (metamorph_reference.py), float64.

Loads odm's checkpoint with load_state_dict(strict=True), replays odm's padded batch (garbage in
every padded token, which the key mask and the flags must keep out) and upstream gradient, and
compares the outputs [action mean, value] and the gradient of every parameter with odm's.
Usage: check_metamorph_golden.py <folder written by metamorph_golden_dump>
"""
import os
import sys

import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import safetensors_io  # noqa: E402
from metamorph_reference import Metamorph  # noqa: E402

TOLERANCE, FLOOR = 1e-9, 1e-3


def compare(case, name, odm, ref):
    scale = max(ref.abs().max().item(), FLOOR)
    err = (odm - ref).abs().max().item() / scale
    status = "ok" if err <= TOLERANCE and odm.shape == ref.shape else "MISMATCH"
    print(f"  {case:14s} {name:44s} rel err {err:.2e}  {status}")
    return status == "ok"


def check(folder, case):
    weights, meta = safetensors_io.load(os.path.join(folder, case + ".safetensors"))
    dims = [int(meta[k]) for k in ("tokens", "features", "slots", "extero", "width", "layers", "ffn",
                                    "extero_width")]
    model = Metamorph(*dims).double()
    model.load_state_dict(weights, strict=True)
    io, _ = safetensors_io.load(os.path.join(folder, case + "_io.safetensors"))
    mean, value = model(io["flat"])
    y = torch.cat([mean, value], dim=1)
    y.backward(io["seed"])
    ok = compare(case, "output [mean, value]", io["y"], y.detach())
    for name, p in model.named_parameters():
        ok &= compare(case, "grad." + name, io["grad." + name].reshape(p.shape), p.grad)
    return ok


def main():
    folder = sys.argv[1]
    ok = check(folder, "with_extero")
    ok &= check(folder, "proprioception")
    print("all outputs and gradients match" if ok else "MISMATCH")
    sys.exit(0 if ok else 1)


if __name__ == "__main__":
    main()
