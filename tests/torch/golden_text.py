"""The text format of tests/golden/*.txt, shared by the make_*_golden.py scripts.

Each tensor is two lines: "name rows cols", then its values in row-major order as Python reprs
(exact doubles). 0-D tensors are 1 x 1, 1-D are n x 1, higher ones are d0 x (the rest).
"""
import torch


def entry(name, t):
    t = torch.as_tensor(t).detach()
    t = t.reshape(t.shape[0] if t.dim() else 1, -1)
    return [f"{name} {t.shape[0]} {t.shape[1]}", " ".join(repr(float(v)) for v in t.reshape(-1))]
