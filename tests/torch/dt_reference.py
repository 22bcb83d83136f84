"""The Decision Transformer in PyTorch, parameter for parameter and name for name as odm's
(include/odm/model/decision_transformer.hpp), written after the DT code's gym model
(decision_transformer/models/decision_transformer.py): embeddings of R, s, a plus a timestep
embedding, tokens interleaved R_0 s_0 a_0 R_1 ..., embed_ln, a causal pre-LN GPT-2 with ReLU
feed-forward and ln_f, tanh(predict_action(h at s_t)). Dropout after embed_ln and on both residual
branches of every block; in the golden test the masks are odm's (dropout_masks), in the
benchmark nn.functional.dropout draws them. Like odm, no dropout on attention probabilities.
Used by tests/torch/check_dt_golden.py and benchmarks/compare_dt.py.
"""
import torch
import torch.nn as nn
import torch.nn.functional as F

from odm_reference import TransformerStack


class DecisionTransformer(nn.Module):
    def __init__(self, state_dim, act_dim, width=128, layers=3, max_timestep=1000, dropout=0.1):
        super().__init__()
        self.width, self.dropout = width, dropout
        self.embed_timestep = nn.Embedding(max_timestep, width)
        self.embed_return = nn.Linear(1, width)
        self.embed_state = nn.Linear(state_dim, width)
        self.embed_action = nn.Linear(act_dim, width)
        self.embed_ln = nn.LayerNorm(width)
        self.transformer = TransformerStack(layers, width, 1, 4 * width)
        self.predict_action = nn.Linear(width, act_dim)

    def forward(self, states, actions, returns_to_go, timesteps, valid, masks=None):
        """states (B, K, n_s), actions (B, K, n_a), returns_to_go (B, K, 1), timesteps (B, K)
        long, valid (B, K) bool; masks: a list of dropout masks (rows x width, already scaled by
        1 / (1 - p)) in odm's order, or None to draw them (training) / skip them (eval)."""
        B, K, _ = states.shape
        W = self.width
        masks = list(masks) if masks is not None else None

        def drop(x):
            if masks is not None:
                return x * masks.pop(0)
            return F.dropout(x, self.dropout, self.training)

        time = self.embed_timestep(timesteps)
        r = self.embed_return(returns_to_go) + time
        s = self.embed_state(states) + time
        a = self.embed_action(actions) + time
        x = torch.stack((r, s, a), dim=2).reshape(B * 3 * K, W)  # R_0 s_0 a_0 R_1 ...
        x = drop(self.embed_ln(x))
        key_mask = valid.repeat_interleave(3, dim=1)
        for blk in self.transformer.blocks:
            x = x + drop(blk.attn(blk.ln1(x), batch=B, causal=True, key_mask=key_mask))
            x = x + drop(blk.fc2(torch.relu(blk.fc1(blk.ln2(x)))))
        y = self.transformer.ln_f(x).reshape(B, K, 3, W)
        return torch.tanh(self.predict_action(y[:, :, 1]))  # from the state tokens


def action_loss(pred, target, valid):
    """MSE over the real steps' action entries, as the DT code's trainer takes it."""
    keep = valid[..., None].expand_as(pred)
    return ((pred - target) ** 2)[keep].mean()
