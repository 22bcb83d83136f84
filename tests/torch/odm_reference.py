"""PyTorch modules equivalent to odm's layers, parameter for parameter and name for name.

Their state_dict keys are the names odm's visitor gives (attn.q.weight, ln1.bias, fc2.weight,
blocks.0.attn.o.bias, ln_f.weight), so a checkpoint odm writes loads with load_state_dict.
Tokens are rows, sequence after sequence: x is (batch * len) x width, as in odm.
Used by the golden test (tests/torch/check_transformer_golden.py) and the benchmark
(benchmarks/compare_transformer.py).
"""
import math

import torch
import torch.nn as nn


class MultiHeadAttention(nn.Module):
    def __init__(self, width, heads):
        super().__init__()
        self.heads = heads
        self.q, self.k, self.v, self.o = (nn.Linear(width, width) for _ in range(4))

    def forward(self, x, memory=None, batch=1, causal=False, key_mask=None):
        mem = x if memory is None else memory
        width, h = x.shape[1], self.heads
        tq, tk, d = x.shape[0] // batch, mem.shape[0] // batch, width // h
        q = self.q(x).view(batch, tq, h, d).transpose(1, 2)
        k = self.k(mem).view(batch, tk, h, d).transpose(1, 2)
        v = self.v(mem).view(batch, tk, h, d).transpose(1, 2)
        scores = q @ k.transpose(-2, -1) / math.sqrt(d)
        allowed = torch.ones(tq, tk, dtype=torch.bool)
        if causal:  # query i sees keys j <= i + (tk - tq)
            allowed = torch.arange(tk)[None, :] <= torch.arange(tq)[:, None] + (tk - tq)
        allowed = allowed[None, None].expand(batch, 1, tq, tk)
        if key_mask is not None:
            allowed = allowed & key_mask[:, None, None, :]
        p = scores.masked_fill(~allowed, float("-inf")).softmax(-1)
        p = torch.where(allowed.any(-1, keepdim=True), p, torch.zeros_like(p))  # no visible key: 0
        y = (p @ v).transpose(1, 2).reshape(batch * tq, width)
        return self.o(y)


class TransformerBlock(nn.Module):
    def __init__(self, width, heads, ffn_width=0, cross=False, activation="relu"):
        super().__init__()
        ffn = ffn_width or 4 * width
        self.ln1 = nn.LayerNorm(width)
        self.attn = MultiHeadAttention(width, heads)
        if cross:
            self.ln_cross = nn.LayerNorm(width)
            self.cross_attn = MultiHeadAttention(width, heads)
        self.ln2 = nn.LayerNorm(width)
        self.fc1 = nn.Linear(width, ffn)
        self.fc2 = nn.Linear(ffn, width)
        self.act = torch.relu if activation == "relu" else torch.tanh
        self.cross = cross

    def forward(self, x, batch=1, causal=False, key_mask=None, memory=None, cross_batch=None,
                cross_key_mask=None):
        h = self.ln1(x)
        x = x + self.attn(h, batch=batch, causal=causal, key_mask=key_mask)
        if self.cross:
            x = x + self.cross_attn(self.ln_cross(x), memory, batch=cross_batch or batch,
                                    key_mask=cross_key_mask)
        return x + self.fc2(self.act(self.fc1(self.ln2(x))))


class TransformerStack(nn.Module):
    def __init__(self, layers, width, heads, ffn_width=0, cross=False, final_norm=True):
        super().__init__()
        self.blocks = nn.ModuleList(TransformerBlock(width, heads, ffn_width, cross)
                                    for _ in range(layers))
        self.ln_f = nn.LayerNorm(width) if final_norm else None

    def forward(self, x, **kw):
        for b in self.blocks:
            x = b(x, **kw)
        return self.ln_f(x) if self.ln_f is not None else x
