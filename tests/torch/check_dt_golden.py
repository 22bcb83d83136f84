#!/usr/bin/python3
"""odm's Decision Transformer against tests/torch/dt_reference.py in float64: the weights odm
wrote load with load_state_dict(strict=True); the same inputs, padding and dropout masks give the
same actions, loss and gradient of every parameter.
Usage: check_dt_golden.py <folder written by dt_golden_dump>
"""
import os
import sys

import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import safetensors_io  # noqa: E402
from dt_reference import DecisionTransformer, action_loss  # noqa: E402

TOLERANCE, FLOOR = 1e-9, 1e-3


def compare(name, odm, ref):
    scale = max(ref.abs().max().item(), FLOOR)
    err = (odm.reshape(ref.shape) - ref).abs().max().item() / scale if odm.numel() == ref.numel() else float("inf")
    status = "ok" if err <= TOLERANCE else "MISMATCH"
    print(f"  {name:44s} rel err {err:.2e}  {status}")
    return status == "ok"


def main():
    folder = sys.argv[1]
    weights, _ = safetensors_io.load(os.path.join(folder, "dt.safetensors"))
    io, meta = safetensors_io.load(os.path.join(folder, "dt_io.safetensors"))
    B, K = int(meta["batch"]), int(meta["context"])
    ns, na = io["states"].shape[1], io["actions"].shape[1]
    model = DecisionTransformer(ns, na, int(meta["width"]), int(meta["layers"]), int(meta["max_timestep"]),
                                float(meta["dropout"])).double()
    model.load_state_dict(weights, strict=True)
    masks = [io[f"dropout_mask.{i}"] for i in range(int(meta["masks"]))]
    valid = io["valid"].bool().reshape(B, K)
    pred = model(io["states"].reshape(B, K, ns), io["actions"].reshape(B, K, na),
                 io["returns_to_go"].reshape(B, K, 1), io["timesteps"].long().reshape(B, K), valid, masks)
    loss = action_loss(pred, io["target_actions"].reshape(B, K, na), valid)
    loss.backward()
    ok = compare("action_pred", io["action_pred"], pred.detach().reshape(B * K, na))
    ok &= compare("loss", io["loss"], loss.detach().reshape(1, 1))
    for name, p in model.named_parameters():
        ok &= compare("grad." + name, io["grad." + name], p.grad)
    print("all outputs and gradients match" if ok else "MISMATCH")
    sys.exit(0 if ok else 1)


if __name__ == "__main__":
    main()
