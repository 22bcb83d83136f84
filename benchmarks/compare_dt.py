#!/usr/bin/python3
"""A Decision Transformer train step, odm against PyTorch in the same run (issue 17, item 6).

Shapes: the DT paper's gym settings: batch 64 windows of 20 steps (3 x 20 tokens), width 128,
3 layers, 1 head, dropout 0.1, hopper's sizes (n_s 11, n_a 3). One step, both sides: dropout
masks drawn, forward, action MSE over the real steps, backward, global gradient-norm clipping at
0.25, AdamW (lr 1e-4, weight decay 1e-4). odm's step also draws its batch from a dataset
(data::WindowSampler, normalising states); PyTorch's batch is made once beforehand, which only
favours PyTorch. PyTorch runs tests/torch/dt_reference.py's DecisionTransformer, the same
computation parameter for parameter (tests/torch/check_dt_golden.py). Each side gets the same
thread count (odm: ODM_NUM_THREADS; PyTorch: torch.set_num_threads and OPENBLAS_NUM_THREADS,
set before PyTorch starts, in a child process). Rounds alternate odm and PyTorch; medians.

    benchmarks/run_compare.sh --dt [--update-doc docs/baselines.md]
"""
import argparse
import json
import os
import statistics
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
from doc_section import replace_section  # noqa: E402
import torch_blas  # noqa: E402

BATCH, CONTEXT, NS, NA = 64, 20, 11, 3


def torch_worker(threads):
    import torch
    sys.path.insert(0, os.path.join(HERE, "..", "tests", "torch"))
    from dt_reference import DecisionTransformer, action_loss
    torch.set_num_threads(threads)
    torch.manual_seed(0)
    model = DecisionTransformer(NS, NA)
    model.train()
    opt = torch.optim.AdamW(model.parameters(), lr=1e-4, weight_decay=1e-4)
    states = torch.randn(BATCH, CONTEXT, NS)
    actions = torch.randn(BATCH, CONTEXT, NA).tanh()
    rtg = torch.randn(BATCH, CONTEXT, 1)
    timesteps = torch.randint(0, 1000, (BATCH, CONTEXT))
    valid = torch.ones(BATCH, CONTEXT, dtype=torch.bool)
    valid[: BATCH // 4, :5] = False  # some windows start at their episode's start

    def step():
        pred = model(states, actions, rtg, timesteps, valid)
        loss = action_loss(pred, actions, valid)
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 0.25)
        opt.step()
    for _ in range(5):
        step()
    times, cpu = [], []
    for _ in range(5):
        n, t0, c0 = 0, time.perf_counter(), time.process_time()
        while time.perf_counter() - t0 < 0.5:
            step()
            n += 1
        times.append((time.perf_counter() - t0) / n)
        cpu.append((time.process_time() - c0) / n)
    print(json.dumps({"step": statistics.median(times), "cpu": statistics.median(cpu)}))


def run_torch(threads):
    env = dict(os.environ, OPENBLAS_NUM_THREADS=str(threads), OMP_NUM_THREADS=str(threads))
    r = subprocess.run([sys.executable, __file__, "--torch-worker", str(threads)], env=env,
                       check=True, capture_output=True, text=True)
    out = json.loads(r.stdout)
    return out["step"], out["cpu"]


def run_odm(binary, threads):
    env = dict(os.environ, ODM_NUM_THREADS=str(threads))
    r = subprocess.run([binary, "--benchmark_format=json", "--benchmark_min_time=2"], env=env,
                       check=True, capture_output=True, text=True)
    b = json.loads(r.stdout)["benchmarks"][0]
    unit = {"ns": 1e-9, "us": 1e-6, "ms": 1e-3, "s": 1.0}[b["time_unit"]]
    return b["real_time"] * unit, b["cpu_time"] * unit


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("binary", nargs="?")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--threads", default="1")
    ap.add_argument("--update-doc")
    ap.add_argument("--torch-worker", type=int)
    args = ap.parse_args()
    if args.torch_worker:
        return torch_worker(args.torch_worker)

    import torch
    blas = torch_blas.require_fast_blas()
    lines = ["| step | threads | odm (ms) | PyTorch (ms) | PyTorch / odm | target | met | CPU time: odm, PyTorch (ms), ratio |",
             "|---|---:|---:|---:|---:|---:|:---:|---|"]
    short = []
    for threads in [int(t) for t in args.threads.split(",")]:
        o_runs, t_runs = [], []
        for r in range(args.rounds):
            print(f"{threads} thread(s), round {r + 1}/{args.rounds}", file=sys.stderr, flush=True)
            o_runs.append(run_odm(args.binary, threads))
            t_runs.append(run_torch(threads))
        o, t = statistics.median(r[0] for r in o_runs), statistics.median(r[0] for r in t_runs)
        oc, tc = statistics.median(r[1] for r in o_runs), statistics.median(r[1] for r in t_runs)
        met = "yes" if t / o >= 2 else "**no**"
        if t / o < 2:
            short.append(f"{threads} thread(s)")
        lines.append(f"| DT train step, {BATCH} x {CONTEXT} steps | {threads} | {o * 1e3:.2f} | {t * 1e3:.2f} | "
                     f"{t / o:.2f}x | 2x | {met} | {oc * 1e3:.2f}, {tc * 1e3:.2f}, {tc / oc:.2f}x |")
    meta = (f"torch {torch.__version__}, BLAS {', '.join(blas)}; width 128, 3 layers, 1 head, dropout 0.1, "
            f"n_s {NS}, n_a {NA}; sample + forward + backward + clip + AdamW; {args.rounds} alternating rounds, "
            f"medians of wall time (the ratio the target is for) and of CPU time (this process's, which a "
            f"loaded machine disturbs less); odm rounds (ms) {', '.join(f'{x[0] * 1e3:.2f}' for x in o_runs)}, "
            f"PyTorch {', '.join(f'{x[0] * 1e3:.2f}' for x in t_runs)} (last thread count)")
    table = "\n".join(lines) + f"\n\n{meta}\n"
    if short:
        table += "\nBelow target: " + ", ".join(short) + "\n"
    print(table)
    if args.update_doc:
        replace_section(args.update_doc, "dt-speed", table)


if __name__ == "__main__":
    main()
