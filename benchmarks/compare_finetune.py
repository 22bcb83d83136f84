#!/usr/bin/python3
"""ODM finetuning's model work in a PPO iteration, odm against the PyTorch re-implementation, in
one run (issue 16, item 6).

Shapes: `odm finetune`'s defaults (preset tuned, model `small` from scratch: e 64, 2 heads, 2
encoder and 2 time layers of FF 256, T_w 10, prompt, both refinements, interleaved) at --envs 32,
on hopper (K 3, n 2, m 1, x 5) and the Unimal layout of `odm finetune --unimal` (12 limbs x 52
features, 2 slots, x 0; window b on a body of 3 + b mod 10 limbs, each with its own masks and
prompt), float32. Cases (odm: benchmarks/bench_finetune.cpp):
  act <32>        one acting call for the 32 copies: the policy's forward, then sampling. odm's
                  ActingNetwork encodes only each copy's newest step (its window moved by one);
                  PyTorch runs the window's forward in inference mode, as compare_model.py does.
                  odm's act_reencode (every step encoded, no cache) is given beside it.
  update <256>    one update step on a minibatch of 256 windows: the forward of policy, value and
                  L_ft = eta_1 L_PPO + eta_2 L_pretrain (heads on every step: L_pretrain imitates
                  every step's action and predicts every state; L_PPO reads the last step), with
                  eta_1 1, eta_2 1e-5, eta_i 1, eta_p 0.1, clip 0.2, eta_C 0.5; backward,
                  gradient-norm clip 0.5, AdamW (lr 3e-4, eps 1e-5, weight decay 0.01)
PyTorch runs tests/torch/check_model_golden.py's Odm (on tests/torch/odm_reference.py's layers;
equal to odm to 1e-9 in float64 by torch.model_golden), here with per-sample masks for the
Unimal layout. Each side at 1 and 2 threads (ODM_NUM_THREADS; torch.set_num_threads with
OPENBLAS_NUM_THREADS), each measurement a fresh process, rounds alternating odm and PyTorch,
medians; each side's better thread count compared. One iteration's model work at the tuned
preset (32 copies x 256 steps, 5 epochs of minibatch 256) is 256 acting calls plus
5 x 32 = 160 update steps. Each PyTorch process prints the BLAS it mapped and refuses the
reference BLAS (benchmarks/torch_blas.py). Target (issue 16): odm's model work at least 3x faster.

    bash benchmarks/run_compare.sh --finetune [--update-doc docs/finetuning.md]
"""
import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
from doc_section import replace_section  # noqa: E402

WINDOW, COPIES, STEPS, EPOCHS, MINIBATCH = 10, 32, 256, 5, 256
UPDATES = EPOCHS * (COPIES * STEPS // MINIBATCH)
ETA_1, ETA_2, ETA_I, ETA_P = 1.0, 1e-5, 1.0, 0.1
CLIP, CRITIC, MAX_NORM = 0.2, 0.5, 0.5
SMALL = {"width": "64", "layout": "interleaved", "timestep_buckets": "1000", "token_hidden": "",
         "encoder_layers": "2", "encoder_ffn": "256", "time_layers": "2", "time_ffn": "256",
         "prompt": "1", "refine_action": "1", "refine_state": "1"}
TARGET = 3.0


def masks(body, batch):
    """Per-sample masks (B x K x n, B x K x m) and x, as bench_finetune.cpp's bodies."""
    import torch
    if body == "hopper":
        return torch.ones(batch, 3, 2, dtype=torch.bool), torch.ones(batch, 3, 1, dtype=torch.bool), 5
    obs, act = torch.zeros(batch, 12, 52, dtype=torch.bool), torch.zeros(batch, 12, 2, dtype=torch.bool)
    for b in range(batch):
        for k in range(3 + b % 10):
            obs[b, k, :30] = True
            for s in range(2 if k % 2 == 0 else 1):
                obs[b, k, 30 + 11 * s:41 + 11 * s] = True
                act[b, k, s] = True
    return obs, act, 0


def forward(model, name, obs, ext, act, obs_mask, act_mask, valid, timesteps):
    """Odm.forward (tests/torch/check_model_golden.py) with each sample's own masks and prompt:
    returns every step's action mean, value and state prediction, and the cells they keep."""
    import torch
    body, e = model.bodies[name], model.e
    B, T = valid.shape
    K, n, m, x = obs_mask.shape[1], obs_mask.shape[2], act_mask.shape[2], ext.shape[1]
    BT = B * T
    dt = body.log_std.dtype
    prev_valid = torch.zeros_like(valid)
    prev_valid[:, 1:] = valid[:, :-1]
    keep_o = (valid[:, :, None, None] & obs_mask[:, None]).reshape(BT * K, n)
    keep_a = (prev_valid[:, :, None, None] & act_mask[:, None]).reshape(BT * K, m)
    obs = torch.where(keep_o, obs, torch.zeros_like(obs))
    act = torch.where(keep_a, act, torch.zeros_like(act))
    ext = torch.where(valid.reshape(BT, 1), ext, torch.zeros_like(ext))
    jo = obs_mask.any(2)[:, None].expand(B, T, K).reshape(BT, K)
    ja = act_mask.any(2)[:, None].expand(B, T, K).reshape(BT, K)
    pos = body.joint_position.weight.repeat(BT, 1)
    o_p = model.morphology_encoder(body.embed_o(obs) + pos, batch=BT, key_mask=jo)
    a_p = model.morphology_encoder(body.embed_a(act) + pos, batch=BT, key_mask=ja)
    o_z = o_p * jo.reshape(BT * K, 1).to(dt)
    a_z = a_p * ja.reshape(BT * K, 1).to(dt)
    s_in = o_z.reshape(BT, K * e)
    if body.embed_x is not None:
        s_in = torch.cat([s_in, body.embed_x(ext)], 1)
    ts = torch.where(valid, timesteps.clamp(max=model.buckets - 1), torch.zeros_like(timesteps))
    ta = torch.where(prev_valid, (ts - 1).clamp(min=0), torch.zeros_like(ts))
    s_tok = body.state_token(s_in) + model.timestep(ts.reshape(-1))
    a_tok = body.action_token(a_z.reshape(BT, K * e)) + model.timestep(ta.reshape(-1))
    descriptor = torch.stack([torch.full((B,), float(K)), torch.full((B,), float(n)), torch.full((B,), float(m)),
                              torch.full((B,), float(x)), obs_mask.any(2).sum(1).to(dt), obs_mask.sum((1, 2)).to(dt),
                              act_mask.sum((1, 2)).to(dt), obs_mask.sum((1, 2)).to(dt) + x], 1)
    prompt = model.prompt(torch.log1p(descriptor)).view(B, 1, e)
    body_tokens = torch.stack([a_tok.view(B, T, e), s_tok.view(B, T, e)], 2).reshape(B, 2 * T, e)
    seq = torch.cat([prompt, model.bos.expand(B, 1, e), body_tokens], 1)
    keys = torch.cat([torch.ones(B, 2, dtype=torch.bool), torch.stack([prev_valid, valid], 2).reshape(B, 2 * T)], 1)
    L = seq.shape[1]
    out = model.time_model(seq.reshape(B * L, e), batch=B, causal=True, key_mask=keys).view(B, L, e)
    h_state, h_act = out[:, 3::2].reshape(BT, e), out[:, 2::2].reshape(BT, e)
    a_hat = h_state + model.refine_action(h_state, o_z, batch=BT, key_mask=jo)
    s_hat = h_act + model.refine_state(h_act, a_z, batch=BT, key_mask=ja)
    action_cells = act_mask.reshape(B, 1, K * m).expand(B, T, K * m).reshape(BT, K * m)
    state_cells = torch.cat([obs_mask.reshape(B, K * n), torch.ones(B, x, dtype=torch.bool)], 1)
    state_cells = state_cells[:, None].expand(B, T, K * n + x).reshape(BT, K * n + x)
    mean = body.proj_a(a_hat) * action_cells.to(dt)
    value = body.proj_v(h_state)
    state = body.proj_s(s_hat) * state_cells.to(dt)
    return mean, value, state, action_cells, state_cells


def torch_child(case, body, rows, calls, threads):
    """Runs in a fresh process: times one case with PyTorch, prints one JSON line."""
    sys.path.insert(0, os.path.join(HERE, "..", "tests", "torch"))
    import torch
    import torch_blas
    blas = torch_blas.require_fast_blas()
    torch.set_num_threads(threads)
    from check_model_golden import Odm
    torch.manual_seed(0)
    obs_mask, act_mask, x = masks(body, rows)
    K, n, m = obs_mask.shape[1], obs_mask.shape[2], act_mask.shape[2]
    model = Odm(SMALL, {body: (K, n, m, x)})
    with torch.no_grad():
        model.bodies[body].log_std.fill_(-1.0)
    T, BT = WINDOW, rows * WINDOW
    obs, ext, act = torch.randn(BT * K, n), torch.randn(BT, x), torch.randn(BT * K, m)
    valid = torch.ones(rows, T, dtype=torch.bool)
    timesteps = torch.arange(T).repeat(rows, 1)
    last = torch.arange(rows) * T + T - 1
    log_std = model.bodies[body].log_std
    half_log_2pi = 0.5 * math.log(2 * math.pi)

    def policy(mean_all, value_all, action_cells):
        """The PPO heads: each window's last step; a padded slot's log-std 0 (its cells)."""
        cells = action_cells[last].to(mean_all.dtype)
        return mean_all[last], value_all[last], log_std * cells if body == "unimal" else log_std

    times = []
    if case == "act":
        with torch.inference_mode():
            for r in range(calls + 1):
                t0 = time.perf_counter()
                mean_all, value_all, _, cells, _ = forward(model, body, obs, ext, act, obs_mask, act_mask, valid, timesteps)
                mean, value, ls = policy(mean_all, value_all, cells)
                a = mean + ls.exp() * torch.randn_like(mean)
                logp = (-0.5 * ((a - mean) / ls.exp()) ** 2 - ls - half_log_2pi).sum(1)
                if r > 0:
                    times.append(time.perf_counter() - t0)
        del logp, value
    else:
        opt = torch.optim.AdamW(model.parameters(), lr=3e-4, eps=1e-5, weight_decay=0.01)
        with torch.no_grad():
            mean_all, value_all, _, cells, _ = forward(model, body, obs, ext, act, obs_mask, act_mask, valid, timesteps)
            mean, _, ls = policy(mean_all, value_all, cells)
            actions = mean + ls.exp() * torch.randn_like(mean)
            old_logp = (-0.5 * ((actions - mean) / ls.exp()) ** 2 - ls - half_log_2pi).sum(1, keepdim=True)
        adv, ret = torch.randn(rows, 1), torch.randn(rows, 1)
        target_a, target_s = torch.randn(BT, K * m), torch.randn(BT, K * n + x)
        prev_valid = torch.zeros_like(valid)
        prev_valid[:, 1:] = valid[:, :-1]
        for r in range(calls + 1):
            t0 = time.perf_counter()
            mean_all, value_all, state_all, a_cells, s_cells = forward(model, body, obs, ext, act, obs_mask, act_mask,
                                                                       valid, timesteps)
            mean, value, ls = policy(mean_all, value_all, a_cells)
            logp = (-0.5 * ((actions - mean) / ls.exp()) ** 2 - ls - half_log_2pi).sum(1, keepdim=True)
            ratio = torch.exp(logp - old_logp)
            surrogate = torch.min(ratio * adv, ratio.clamp(1 - CLIP, 1 + CLIP) * adv).mean()
            value_loss = ((value - ret) ** 2).mean()
            entropy = (ls + 0.5 + half_log_2pi).sum(1).mean()
            ppo = -surrogate + CRITIC * value_loss - 0.0 * entropy
            keep_a = valid.reshape(BT, 1) & a_cells
            keep_s = prev_valid.reshape(BT, 1) & s_cells  # interleaved: row h predicts s_h
            d_a = torch.where(keep_a, mean_all - target_a, torch.zeros_like(mean_all))
            d_s = torch.where(keep_s, state_all - target_s, torch.zeros_like(state_all))
            pretrain = ETA_I * (d_a * d_a).sum() / keep_a.sum() + ETA_P * (d_s * d_s).sum() / keep_s.sum()
            loss = ETA_1 * ppo + ETA_2 * pretrain
            opt.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), MAX_NORM)
            opt.step()
            if r > 0:
                times.append(time.perf_counter() - t0)
        if not math.isfinite(loss.item()):
            sys.exit("compare_finetune: PyTorch's loss is not finite")
    print(json.dumps({"case": case, "body": body, "rows": rows, "threads": threads, "blas": blas,
                      "torch": torch.__version__, "seconds": statistics.median(times)}))


def run(cmd, env):
    out = subprocess.run(cmd, env=env, check=True, capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("bench", nargs="?", help="build/release/benchmarks/bench_finetune")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--update-doc", default="")
    ap.add_argument("--torch-child", nargs=5, metavar=("CASE", "BODY", "ROWS", "CALLS", "THREADS"))
    a = ap.parse_args()
    if a.torch_child:
        c, body, rows, calls, threads = a.torch_child
        torch_child(c, body, int(rows), int(calls), int(threads))
        return
    load = open("/proc/loadavg").read().split()[:3]
    started = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    cases = [(case, body, rows, calls) for body in ("hopper", "unimal")
             for case, rows, calls in (("act", COPIES, 30), ("update", MINIBATCH, 3))]
    best, reencode = {}, {}
    blas, version = None, None
    at_two = []
    for case, body, rows, calls in cases:
        for threads in (1, 2):
            ours, theirs, again = [], [], []
            for _ in range(a.rounds):
                env = dict(os.environ, ODM_NUM_THREADS=str(threads))
                ours.append(run([a.bench, case, body, str(rows), str(calls)], env)["seconds"])
                if case == "act":
                    again.append(run([a.bench, "act_reencode", body, str(rows), str(calls)], env)["seconds"])
                env = dict(os.environ, OPENBLAS_NUM_THREADS=str(threads), OMP_NUM_THREADS=str(threads))
                r = run([sys.executable, __file__, "--torch-child", case, body, str(rows), str(calls), str(threads)], env)
                blas, version = r["blas"], r["torch"]
                theirs.append(r["seconds"])
            o, t = statistics.median(ours), statistics.median(theirs)
            extra = f"  (odm re-encoding {statistics.median(again) * 1e3:.2f} ms)" if again else ""
            print(f"{body:6s} {case:6s} rows {rows:4d} threads {threads}: odm {o * 1e3:9.2f} ms  PyTorch {t * 1e3:9.2f} ms"
                  f"  ratio {t / o:5.2f}{extra}", flush=True)
            if threads == 2:
                at_two.append(f"{body} {case} odm {o * 1e3:.2f} ms, PyTorch {t * 1e3:.2f} ms")
            for side, v in (("odm", o), ("torch", t)):
                key = (body, case, side)
                if key not in best or v < best[key][0]:
                    best[key] = (v, threads)
            if again and ((body, "odm") not in reencode or statistics.median(again) < reencode[(body, "odm")][0]):
                reencode[(body, "odm")] = (statistics.median(again), threads)
    load_end = open("/proc/loadavg").read().split()[:3]
    lines = ["| body | case | odm | PyTorch | PyTorch / odm |", "|---|---|---|---|---|"]
    verdicts = []
    for body in ("hopper", "unimal"):
        for case, rows in (("act", COPIES), ("update", MINIBATCH)):
            o, ot = best[(body, case, "odm")]
            t, tt = best[(body, case, "torch")]
            what = f"act ({rows} copies)" if case == "act" else f"update (minibatch {rows})"
            lines.append(f"| {body} | {what} | {o * 1e3:.2f} ms ({ot} thr) | {t * 1e3:.2f} ms ({tt} thr) | {t / o:.2f}x |")
            if case == "act":
                r, rt = reencode[(body, "odm")]
                lines.append(f"| {body} | act, odm re-encoding every step (no token cache) | {r * 1e3:.2f} ms ({rt} thr) | "
                             f"{t * 1e3:.2f} ms ({tt} thr) | {t / r:.2f}x |")
        per_iter = {side: STEPS * best[(body, "act", side)][0] + UPDATES * best[(body, "update", side)][0]
                    for side in ("odm", "torch")}
        ratio = per_iter["torch"] / per_iter["odm"]
        lines.append(f"| {body} | **one iteration's model work** ({STEPS} acts at {COPIES} + {UPDATES} updates at "
                     f"{MINIBATCH}) | **{per_iter['odm']:.1f} s** | **{per_iter['torch']:.1f} s** | **{ratio:.2f}x** |")
        verdicts.append(f"{body} {ratio:.2f}x ({'met' if ratio >= TARGET else 'not met'})")
    text = (f"Measured {started} with the command above; load average {' '.join(load)} at the start, "
            f"{' '.join(load_end)} at the end (2 cores, shared). {a.rounds} alternating rounds, fresh processes, "
            f"medians; each side's better thread count.\n\n" + "\n".join(lines) + "\n\n"
            f"At 2 threads: {'; '.join(at_two)}.\n"
            f"Target {TARGET:g}x on the iteration's model work: " + ", ".join(verdicts) + ".\n\n"
            f"PyTorch {version}; its BLAS (from its process maps): " + ", ".join(blas) + "\n")
    print(text)
    if a.update_doc:
        replace_section(a.update_doc, "finetune-speed", text)


if __name__ == "__main__":
    main()
