#!/usr/bin/python3
"""odm's attention, transformer block and stack against the same modules in PyTorch, float64.

Reads the checkpoints odm wrote (weights) into tests/torch/odm_reference.py's modules with
load_state_dict(strict=True), replays the inputs and masks, backpropagates odm's upstream
gradient, and compares the output and every gradient (inputs and all parameters) with odm's.
Usage: check_transformer_golden.py <folder written by transformer_golden_dump>
"""
import os
import sys

import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import safetensors_io  # noqa: E402
from odm_reference import MultiHeadAttention, TransformerBlock, TransformerStack  # noqa: E402

# Relative to the largest entry of the reference tensor, floored at 1e-3: a gradient that is zero
# in exact arithmetic (the key bias: softmax ignores a per-query constant) must then be within
# 1e-12 absolute of it.
TOLERANCE, FLOOR = 1e-9, 1e-3


def compare(case, name, odm, ref):
    scale = max(ref.abs().max().item(), FLOOR)
    err = (odm - ref).abs().max().item() / scale
    status = "ok" if err <= TOLERANCE and odm.shape == ref.shape else "MISMATCH"
    print(f"  {case:9s} {name:28s} rel err {err:.2e}  {status}")
    return status == "ok"


def check(folder, case, module):
    weights, _ = safetensors_io.load(os.path.join(folder, case + ".safetensors"))
    module.double()  # before loading, so the float64 weights are not rounded through float32
    module.load_state_dict(weights, strict=True)
    io, meta = safetensors_io.load(os.path.join(folder, case + "_io.safetensors"))
    batch, causal = int(meta["batch"]), meta["causal"] == "1"
    x = io["x"].clone().requires_grad_(True)
    key_mask = io["key_mask"].bool() if "key_mask" in io else None
    memory = None
    if case == "attention":
        memory = io["memory"].clone().requires_grad_(True)
        y = module(x, memory, batch=batch, causal=causal, key_mask=key_mask)
    else:
        y = module(x, batch=batch, causal=causal, key_mask=key_mask)
    y.backward(io["seed"])
    ok = compare(case, "output", io["y"], y.detach())
    ok &= compare(case, "grad.x", io["grad.x"], x.grad)
    if memory is not None:
        ok &= compare(case, "grad.memory", io["grad.memory"], memory.grad)
    for name, p in module.named_parameters():
        ok &= compare(case, "grad." + name, io["grad." + name].reshape(p.shape), p.grad)
    return ok


def main():
    folder = sys.argv[1]
    torch.manual_seed(0)
    ok = check(folder, "attention", MultiHeadAttention(8, 2))
    ok &= check(folder, "block", TransformerBlock(8, 2, 24))
    ok &= check(folder, "stack", TransformerStack(2, 8, 2, 16))
    print("all outputs and gradients match" if ok else "MISMATCH")
    sys.exit(0 if ok else 1)


if __name__ == "__main__":
    main()
