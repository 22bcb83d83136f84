"""MetaMorph's policy (include/odm/rl/metamorph_actor_critic.hpp) in PyTorch, name for name.

Written from the header's description on odm_reference.py's layers; its state_dict keys are the
names odm's visitor gives (mu_net.limb_embed.weight, v_net.encoder.blocks.0.attn.q.bias, ...), so
odm's checkpoint loads with load_state_dict(strict=True). It reads the padded layout
(include/odm/env/padded_layout.hpp): per sample, K tokens of n features, x exteroceptive values,
K token flags and K m action flags. Used by the golden test (check_metamorph_golden.py) and the
benchmark (benchmarks/compare_metamorph.py).
"""
import math

import torch
import torch.nn as nn

from odm_reference import TransformerStack

HEADS = 2


class LimbTransformer(nn.Module):
    def __init__(self, K, n, x, width, layers, ffn, extero_width, out):
        super().__init__()
        self.K, self.width = K, width
        self.limb_embed = nn.Linear(n, width)
        self.pos_embedding = nn.Parameter(torch.zeros(K, width))
        self.encoder = TransformerStack(layers, width, HEADS, ffn, final_norm=False)
        self.extero_encoder = nn.Linear(x, extero_width) if x > 0 else None
        self.decoder = nn.Linear(width + (extero_width if x > 0 else 0), out)

    def forward(self, tokens, extero, key_mask):
        B = key_mask.shape[0]
        e = self.limb_embed(tokens) * math.sqrt(self.width) + self.pos_embedding.repeat(B, 1)
        h = self.encoder(e, batch=B, key_mask=key_mask)
        if self.extero_encoder is not None:
            ext = torch.relu(self.extero_encoder(extero)).repeat_interleave(self.K, dim=0)
            h = torch.cat([h, ext], dim=1)
        return self.decoder(h)


class Metamorph(nn.Module):
    def __init__(self, K, n, m, x, width, layers, ffn, extero_width):
        super().__init__()
        self.K, self.n, self.m, self.x = K, n, m, x
        self.mu_net = LimbTransformer(K, n, x, width, layers, ffn, extero_width, m)
        self.v_net = LimbTransformer(K, n, x, width, layers, ffn, extero_width, 1)

    def split(self, flat):
        """The padded observation's parts: tokens (B K x n), exteroception, key mask, action flags."""
        K, n, m, x = self.K, self.n, self.m, self.x
        B = flat.shape[0]
        tokens = flat[:, :K * n].reshape(B * K, n)
        extero = flat[:, K * n:K * n + x]
        keys = flat[:, K * n + x:K * n + x + K] > 0.5
        act = (flat[:, K * n + x + K:] > 0.5).to(flat.dtype)
        return tokens, extero, keys, act

    def forward(self, flat):
        tokens, extero, keys, act = self.split(flat)
        B = flat.shape[0]
        mean = self.mu_net(tokens, extero, keys).reshape(B, self.K * self.m) * act
        v = self.v_net(tokens, extero, keys).reshape(B, self.K)
        w = keys.to(flat.dtype)
        value = (v * w).sum(1, keepdim=True) / w.sum(1, keepdim=True)
        return mean, value
