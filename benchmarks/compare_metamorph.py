#!/usr/bin/python3
"""MetaMorph's model work in a PPO iteration, odm against the PyTorch re-implementation, in one run
(issue 17, item 6).

Cases, MetaMorph's policy (width 128, 5 layers, 2 heads, ffn 1024; two networks, mu and v) on the
Unimal layout (12 limbs x 52 features, 24 action slots), float32, bodies of 3..12 limbs:
  act <32>        one acting forward for MetaMorph's 32 copies (no gradient; PyTorch: no_grad)
  update <M>      one PPO step on a minibatch of M: the policy and the loss (ratio clip, value
                  clip), backward, gradient-norm clip 0.5, Adam
PyTorch runs tests/torch/metamorph_reference.py's Metamorph (equal to odm to 1e-9 in float64 by
torch.metamorph_golden). odm: benchmarks/bench_metamorph.cpp. Each side at 1 and 2 threads
(ODM_NUM_THREADS; torch.set_num_threads with OPENBLAS_NUM_THREADS), each measurement a fresh
process, rounds alternating odm and PyTorch, medians; each side's better thread count compared.
An iteration of MetaMorph's (32 copies x 2560 steps, 8 epochs of minibatch 5120) is then
2560 acting calls plus 8 x 16 = 128 update steps; the update at 5120 is extrapolated linearly from
M (stated in the output). Each PyTorch process prints the BLAS it mapped and refuses the
reference BLAS (benchmarks/torch_blas.py).

    bash benchmarks/run_compare.sh --metamorph [--update-doc docs/benchmarks.md]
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

K, N, M_SLOTS = 12, 52, 2
STEPS, COPIES, EPOCHS, MINIBATCH = 2560, 32, 8, 5120


def torch_child(case, rows, calls, threads):
    """Runs in a fresh process: times one case with PyTorch, prints one JSON line."""
    sys.path.insert(0, os.path.join(HERE, "..", "tests", "torch"))
    import torch
    import torch_blas
    blas = torch_blas.require_fast_blas()
    torch.set_num_threads(threads)
    from metamorph_reference import Metamorph
    torch.manual_seed(0)
    model = Metamorph(K, N, M_SLOTS, 0, 128, 5, 1024, 64)
    flat = torch.zeros(rows, K * N + K + K * M_SLOTS)
    for b in range(rows):
        limbs = 3 + b % 10
        flat[b, :limbs * N] = torch.randn(limbs * N)
        flat[b, K * N:K * N + limbs] = 1
        for k in range(limbs):
            flat[b, K * N + K + 2 * k] = 1
            if k % 2 == 0:
                flat[b, K * N + K + 2 * k + 1] = 1
    times = []
    if case == "act":
        with torch.no_grad():
            for r in range(calls + 1):
                t0 = time.perf_counter()
                model(flat)
                if r > 0:
                    times.append(time.perf_counter() - t0)
    else:
        opt = torch.optim.Adam(model.parameters(), lr=3e-4, eps=1e-5)
        act, adv = torch.randn(rows, K * M_SLOTS), torch.randn(rows, 1)
        ret, old_v = torch.randn(rows, 1), torch.randn(rows, 1)
        log_std = torch.full((1, K * M_SLOTS), math.log(0.9))
        for r in range(calls + 1):
            t0 = time.perf_counter()
            mean, v = model(flat)
            logp = (-0.5 * ((act - mean) / log_std.exp()) ** 2 - log_std
                    - 0.5 * math.log(2 * math.pi)).sum(1, keepdim=True)
            ratio = torch.exp(logp + 30.0)
            surrogate = torch.min(ratio * adv, ratio.clamp(0.8, 1.2) * adv).mean()
            value_loss = torch.max((v - ret) ** 2, (old_v + (v - old_v).clamp(-0.2, 0.2) - ret) ** 2).mean()
            loss = -surrogate + 0.25 * value_loss
            opt.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), 0.5)
            opt.step()
            if r > 0:
                times.append(time.perf_counter() - t0)
    print(json.dumps({"case": case, "rows": rows, "threads": threads, "blas": blas,
                      "seconds": statistics.median(times)}))


def run(cmd, env):
    out = subprocess.run(cmd, env=env, check=True, capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("bench", nargs="?", help="build/release/benchmarks/bench_metamorph")
    ap.add_argument("--minibatch", type=int, default=512, help="update rows timed (MetaMorph's 5120 extrapolated)")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--update-doc", default="")
    ap.add_argument("--torch-child", nargs=4, metavar=("CASE", "ROWS", "CALLS", "THREADS"))
    a = ap.parse_args()
    if a.torch_child:
        c, rows, calls, threads = a.torch_child
        torch_child(c, int(rows), int(calls), int(threads))
        return
    cases = [("act", COPIES, 20), ("update", a.minibatch, 2)]
    best = {}
    blas = None
    for case, rows, calls in cases:
        for threads in (1, 2):
            ours, theirs = [], []
            for _ in range(a.rounds):
                env = dict(os.environ, ODM_NUM_THREADS=str(threads))
                ours.append(run([a.bench, case, str(rows), str(calls)], env)["seconds"])
                env = dict(os.environ, OPENBLAS_NUM_THREADS=str(threads), OMP_NUM_THREADS=str(threads))
                r = run([sys.executable, __file__, "--torch-child", case, str(rows), str(calls), str(threads)], env)
                blas = r["blas"]
                theirs.append(r["seconds"])
            o, t = statistics.median(ours), statistics.median(theirs)
            print(f"{case:6s} rows {rows:5d} threads {threads}: odm {o * 1e3:9.2f} ms  PyTorch {t * 1e3:9.2f} ms"
                  f"  ratio {t / o:5.2f}", flush=True)
            for side, v in (("odm", o), ("torch", t)):
                key = (case, side)
                if key not in best or v < best[key][0]:
                    best[key] = (v, threads)
    scale = MINIBATCH / a.minibatch
    per_iter = {}
    for side in ("odm", "torch"):
        act, upd = best[("act", side)][0], best[("update", side)][0]
        per_iter[side] = STEPS * act + EPOCHS * (STEPS * COPIES // MINIBATCH) * upd * scale
    lines = ["| case | odm | PyTorch | PyTorch / odm |", "|---|---|---|---|"]
    for case, rows, _ in cases:
        o, ot = best[(case, "odm")]
        t, tt = best[(case, "torch")]
        lines.append(f"| {case} ({rows} rows) | {o * 1e3:.2f} ms ({ot} thr) | {t * 1e3:.2f} ms ({tt} thr) | "
                     f"{t / o:.2f}x |")
    lines.append(f"| one MetaMorph iteration's model work (2560 x act at 32 + 128 updates at 5120, "
                 f"the update extrapolated x{scale:g} from {a.minibatch}) | {per_iter['odm'] / 60:.1f} min | "
                 f"{per_iter['torch'] / 60:.1f} min | {per_iter['torch'] / per_iter['odm']:.2f}x |")
    text = "\n".join(lines) + "\n\nPyTorch's BLAS (from its process maps): " + ", ".join(blas) + "\n"
    print(text)
    if a.update_doc:
        replace_section(a.update_doc, "metamorph-speed", text)


if __name__ == "__main__":
    main()
