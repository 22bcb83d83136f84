#!/usr/bin/python3
"""The pretraining loss (include/odm/pretrain/pretrain_loss.hpp) against PyTorch, float64.

On tests/torch/check_model_golden.py's re-implementation of the model (strict state_dict), the loss
is written here from the paper's definition and the masking rules of the header's comment:
  L = eta_i MSE(a-hat, a) + eta_p MSE(s-hat, s), each the mean over kept cells;
  actions kept at real steps and present (joint, slot) cells;
  states: interleaved row h predicts s_h, kept where step h - 1 is real (t = 0 out);
          step tokens row h predicts s_{h+1}, kept where h + 1 < T and step h is real;
          present observation cells and all exteroception.
Compares odm's total, imitation and prediction terms and the gradient of every parameter.
Usage: check_pretrain_loss.py <folder written by pretrain_loss_golden_dump>
"""
import os
import sys

import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import safetensors_io  # noqa: E402
from check_model_golden import Odm  # noqa: E402

TOLERANCE, FLOOR = 1e-9, 1e-3  # as check_model_golden.py: relative to the tensor's largest entry, at least 1e-3


def masked_mse(pred, target, keep):
    d = torch.where(keep, pred - torch.where(keep, target, torch.zeros_like(target)), torch.zeros_like(pred))
    n = int(keep.sum())
    return (d * d).sum() / n if n > 0 else pred.sum() * 0


def check(folder, tag):
    weights, meta = safetensors_io.load(os.path.join(folder, tag + ".safetensors"))
    bodies = ("hopper", "tiny")
    ios = {b: safetensors_io.load(os.path.join(folder, f"{tag}_{b}_io.safetensors"))[0] for b in bodies}
    shapes = {b: (io["obs_mask"].shape[0], io["obs_mask"].shape[1], io["act_mask"].shape[1],
                  io["exteroception"].shape[1]) for b, io in ios.items()}
    model = Odm(meta, shapes).double()
    model.load_state_dict(weights, strict=True)
    ok, worst = True, 0.0
    for b in bodies:
        io = ios[b]
        obs_mask, act_mask, valid = io["obs_mask"].bool(), io["act_mask"].bool(), io["valid"].bool()
        K, n = obs_mask.shape
        m, x = act_mask.shape[1], io["exteroception"].shape[1]
        B, T = valid.shape
        model.zero_grad(set_to_none=True)
        y = model(b, io["observations"], io["exteroception"], io["previous_actions"], obs_mask, act_mask, valid,
                  io["timesteps"].long())
        mean, state = y[:, :K * m], y[:, K * m + 1:]
        keep_a = valid.reshape(B * T, 1) & act_mask.reshape(1, K * m)
        cells = torch.cat([obs_mask.reshape(1, K * n), torch.ones(1, x, dtype=torch.bool)], 1)
        target_s = torch.cat([io["target_observations"], io["target_exteroception"]], 1).view(B, T, -1)
        if meta["layout"] == "interleaved":
            rows = torch.zeros(B, T, dtype=torch.bool)
            rows[:, 1:] = valid[:, :-1]
            target = target_s
        else:
            rows = torch.zeros(B, T, dtype=torch.bool)
            rows[:, :-1] = valid[:, :-1]
            target = torch.cat([target_s[:, 1:], torch.zeros_like(target_s[:, :1])], 1)
        keep_s = rows.reshape(B * T, 1) & cells
        eta_i, eta_p = io["loss_terms"][0, 3].item(), io["loss_terms"][0, 4].item()
        imitation = masked_mse(mean, io["target_actions"], keep_a)
        prediction = masked_mse(state, target.reshape(B * T, -1), keep_s)
        total = eta_i * imitation + eta_p * prediction
        total.backward()
        case = f"{tag}/{b}"
        for name, ours, theirs in (("total", io["loss_terms"][0, 0], total), ("imitation", io["loss_terms"][0, 1], imitation),
                                   ("prediction", io["loss_terms"][0, 2], prediction)):
            err = abs(ours.item() - theirs.item()) / max(abs(theirs.item()), FLOOR)
            worst = max(worst, err)
            good = err <= TOLERANCE
            ok &= good
            print(f"  {case:20s} {name:12s} odm {ours.item():.12g} torch {theirs.item():.12g} rel err {err:.1e}"
                  f"  {'ok' if good else 'MISMATCH'}")
        compared = 0
        for name, p in model.named_parameters():
            key = "grad." + name
            got = p.grad if p.grad is not None else torch.zeros_like(p)
            if key not in io:
                if p.grad is not None and got.abs().max().item() > 0:
                    print(f"  {case}: {name} has a gradient here but odm's loss did not reach it  MISMATCH")
                    ok = False
                continue
            ref = io[key].reshape(p.shape)
            err = (ref - got).abs().max().item() / max(ref.abs().max().item(), FLOOR)
            worst, compared = max(worst, err), compared + 1
            if err > TOLERANCE:
                print(f"  {case}: grad {name} rel err {err:.2e}  MISMATCH")
                ok = False
        print(f"  {case:20s} {compared} parameter gradients compared")
    print(f"{tag}: worst relative error {worst:.2e}")
    return ok


def main():
    folder = sys.argv[1]
    ok = check(folder, "interleaved")
    ok &= check(folder, "step_tokens")
    print("the pretraining loss and its gradients match" if ok else "MISMATCH")
    sys.exit(0 if ok else 1)


if __name__ == "__main__":
    main()
