#!/usr/bin/python3
"""The ODM model, odm against the PyTorch re-implementation, in one run (issue 13, item 8).

Cases (paper preset: e 128, 2 heads, T_w 10; bodies as in benchmarks/bench_model.cpp):
  train/<body>         one pretraining step at batch 64: forward, backward, AdamW
  act/<body>/<copies>  acting for 1 and 32 copies whose windows move one step a call: odm's
                       forward-only ActingNetwork (encodes the new step only); PyTorch runs the
                       window's forward in inference mode
A second table gives odm's acting variants on 1 thread (the same network re-encoding every step,
and the training graph's forward as acting ran before) with their graph memory.
PyTorch runs tests/torch/check_model_golden.py's Odm (checked equal to odm to 1e-9 in float64 by
torch.model_golden), in float32, at 1 and 2 threads (torch.set_num_threads and
OPENBLAS_NUM_THREADS, set before it starts), odm at 1 and 2 (ODM_NUM_THREADS); each side's
better count is compared. Every case runs in a fresh process so its peak resident memory
(ru_maxrss from wait4) is its own; this parent never imports PyTorch, so a child's figure does
not start from a copy of the parent's pages (ru_maxrss counts the forked image too). Rounds alternate odm and PyTorch; medians. Each PyTorch process checks
its own memory maps and refuses the reference BLAS (benchmarks/torch_blas.py).

    bash benchmarks/run_compare.sh --model [--update-doc docs/benchmarks.md]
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
sys.path.insert(0, os.path.join(HERE, "..", "tests", "torch"))
from doc_section import replace_section  # noqa: E402
import torch_blas  # noqa: E402

WINDOW, TRAIN_BATCH = 10, 64
BODIES = {"hopper": 0, "unimal": 1}
CASES = [("train", "hopper", 64), ("train", "unimal", 64), ("act", "hopper", 1),
         ("act", "hopper", 32), ("act", "unimal", 1), ("act", "unimal", 32)]
# 2-core FP32 peak: 2 cores x 64 FLOPs/cycle (avx512f: 16 float lanes x 2 FMA pipes x 2 FLOPs)
# x 3.64 GHz, the clock implied by the 233 GFLOP/s one core's FMA loop reaches (FACTS.md);
# /proc/cpuinfo shows only the VM's nominal 2.1 GHz.
CORES, FLOPS_PER_CYCLE, GHZ = 2, 64, 3.64
PEAK = CORES * FLOPS_PER_CYCLE * GHZ * 1e9


def masks(body):
    """The bodies of tests/support/model_bodies.hpp: hopper_like() and unimal_like(.., 12)."""
    import torch
    if body == "hopper":
        return torch.ones(3, 2, dtype=torch.bool), torch.ones(3, 1, dtype=torch.bool), 5
    obs, act = torch.zeros(12, 52, dtype=torch.bool), torch.zeros(12, 2, dtype=torch.bool)
    for k in range(12):
        obs[k, :30] = True
        for s in range(2 if k % 2 == 0 else 1):
            obs[k, 30 + 11 * s:41 + 11 * s] = True
            act[k, s] = True
    return obs, act, 0


def peer(body):
    from check_model_golden import Odm
    om, am, x = masks(body)
    meta = {"width": "128", "layout": "interleaved", "timestep_buckets": "1000", "token_hidden": "",
            "encoder_layers": "5", "encoder_ffn": "1024", "time_layers": "3", "time_ffn": "1024",
            "prompt": "1", "refine_action": "1", "refine_state": "1"}
    return Odm(meta, {body: (om.shape[0], om.shape[1], am.shape[1], x)}), om, am, x


def inputs(body, batch, om, am, x):
    import torch
    g = torch.Generator().manual_seed(0)
    K, n, m = om.shape[0], om.shape[1], am.shape[1]
    BT = batch * WINDOW
    valid = torch.ones(batch, WINDOW, dtype=torch.bool)
    valid[0, 0] = False  # sample 0 starts its episode one step into the window, as in odm's
    ts = torch.arange(WINDOW).repeat(batch, 1)
    return (torch.rand(BT * K, n, generator=g), torch.rand(BT, x, generator=g),
            torch.rand(BT * K, m, generator=g), om, am, valid, ts)


def train_flops(body):
    """Product FLOPs of one forward at batch 64 (every Linear and both attention products), x 3."""
    import torch
    import torch.nn as nn
    model, om, am, x = peer(body)
    total = [0]

    def linear(mod, inp, out):
        total[0] += 2 * inp[0].numel() * mod.out_features

    hooks = [mod.register_forward_hook(linear) for mod in model.modules() if isinstance(mod, nn.Linear)]
    # the attention products (scores, p @ v) are the 4-d matmuls: counted for one forward
    orig = torch.Tensor.__matmul__

    def matmul(a, b):
        r = orig(a, b)
        if a.dim() == 4:
            total[0] += 2 * a.shape[0] * a.shape[1] * a.shape[2] * a.shape[3] * b.shape[-1]
        return r
    torch.Tensor.__matmul__ = matmul
    try:
        with torch.no_grad():
            model(body, *inputs(body, TRAIN_BATCH, om, am, x))
    finally:
        torch.Tensor.__matmul__ = orig
        for h in hooks:
            h.remove()
    return 3 * total[0]


def torch_worker(kind, body, copies, threads, min_time):
    import torch
    blas = torch_blas.require_fast_blas()
    torch.set_num_threads(threads)
    torch.manual_seed(0)
    model, om, am, x = peer(body)
    data = inputs(body, copies, om, am, x)
    K, m = om.shape[0], am.shape[1]
    if kind == "train":
        opt = torch.optim.AdamW(model.parameters(), lr=1e-4, weight_decay=0.01)
        y0 = model(body, *data)
        ta, tsn = torch.randn(y0.shape[0], K * m), torch.randn(y0.shape[0], y0.shape[1] - K * m - 1)

        def step():
            opt.zero_grad(set_to_none=True)
            y = model(body, *data)
            loss = torch.nn.functional.mse_loss(y[:, :K * m], ta) + \
                0.1 * torch.nn.functional.mse_loss(y[:, K * m + 1:], tsn)
            loss.backward()
            opt.step()
    else:
        def step():
            with torch.inference_mode():
                model(body, *data)
    step()
    times, t_end = [], time.perf_counter() + min_time
    while len(times) < 2 or time.perf_counter() < t_end:
        t0 = time.perf_counter()
        step()
        times.append(time.perf_counter() - t0)
    print(json.dumps({"seconds": statistics.median(times), "blas": blas}))


def run(cmd, env):
    """Runs cmd; returns its stdout and the peak resident memory of that process alone (MiB)."""
    p = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    out = p.stdout.read()
    err = p.stderr.read()
    _, status, usage = os.wait4(p.pid, 0)
    if os.waitstatus_to_exitcode(status) != 0:
        sys.exit(f"{' '.join(cmd)} failed:\n{err}")
    return out, usage.ru_maxrss / 1024.0


def run_odm(binary, kind, body, copies, threads, min_time, variant="", counters=False):
    name = (f"BM_model_train/body:{BODIES[body]}/real_time" if kind == "train" else
            f"BM_model_act{variant}/body:{BODIES[body]}/copies:{copies}/real_time")
    env = dict(os.environ, ODM_NUM_THREADS=str(threads))
    out, rss = run([binary, f"--benchmark_filter=^{name}$", "--benchmark_format=json",
                    f"--benchmark_min_time={min_time}", "--benchmark_repetitions=3"], env)
    reps = [b for b in json.loads(out)["benchmarks"] if b.get("run_type") == "iteration"]
    scale = {"ns": 1e-9, "us": 1e-6, "ms": 1e-3, "s": 1.0}[reps[0]["time_unit"]]
    t = statistics.median(b["real_time"] for b in reps) * scale
    return (t, rss, reps[0].get("graph_MiB", float("nan"))) if counters else (t, rss)


def run_torch(kind, body, copies, threads, min_time):
    env = dict(os.environ, OPENBLAS_NUM_THREADS=str(threads), OMP_NUM_THREADS=str(threads))
    out, rss = run([sys.executable, __file__, "--torch-worker", kind, body, str(copies),
                    str(threads), str(min_time)], env)
    r = json.loads(out)
    return r["seconds"], rss, r["blas"]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("binary", nargs="?")
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--min-time", type=float, default=1.0)
    ap.add_argument("--update-doc")
    ap.add_argument("--torch-worker", nargs=5)
    ap.add_argument("--info-worker", action="store_true")
    args = ap.parse_args()
    if args.info_worker:
        import torch
        return print(json.dumps({"version": torch.__version__,
                                 "flops": {b: train_flops(b) for b in BODIES}}))
    if args.torch_worker:
        k, b, c, t, mt = args.torch_worker
        return torch_worker(k, b, int(c), int(t), float(mt))

    load = open("/proc/loadavg").read().split()[:3]
    info = json.loads(run([sys.executable, __file__, "--info-worker"], dict(os.environ))[0])
    flops = info["flops"]
    res = {c: {s: [] for s in ("odm1", "odm2", 1, 2)} for c in CASES}
    rss = {c: {s: 0.0 for s in ("odm1", "odm2", 1, 2)} for c in CASES}
    blas = set()
    for r in range(args.rounds):
        for c in CASES:
            print(f"round {r + 1}/{args.rounds}: {c}", file=sys.stderr, flush=True)
            for threads in (1, 2):
                t, m = run_odm(args.binary, *c, threads, args.min_time)
                res[c][f"odm{threads}"].append(t)
                rss[c][f"odm{threads}"] = max(rss[c][f"odm{threads}"], m)
                t, m, b = run_torch(*c, threads, args.min_time)
                res[c][threads].append(t)
                rss[c][threads] = max(rss[c][threads], m)
                blas.update(b)
    variants = {c: {v: [] for v in ("", "_reencode", "_graph")} for c in CASES if c[0] == "act"}
    variant_mem = {}
    for r in range(args.rounds):
        for c in variants:
            for v in variants[c]:
                t, m, g = run_odm(args.binary, *c, 1, args.min_time, v, counters=True)
                variants[c][v].append(t)
                variant_mem[(c, v)] = (max(variant_mem.get((c, v), (0, 0))[0], m), g)
    load_end = open("/proc/loadavg").read().split()[:3]
    lines = ["| case | odm 1 thr (ms) | odm 2 thr (ms) | PyTorch 1 thr (ms) | PyTorch 2 thr (ms) | best PyTorch / best odm "
             "| target | met | odm GFLOP/s | of 2-core peak (target 50%) | peak RSS odm / PyTorch (MiB) |",
             "|---|---:|---:|---:|---:|---:|---:|:---:|---:|---:|---:|"]
    short = []
    for c in CASES:
        kind, body, copies = c
        o1, o2 = statistics.median(res[c]["odm1"]), statistics.median(res[c]["odm2"])
        ob = 1 if o1 <= o2 else 2
        o = min(o1, o2)
        t1, t2 = statistics.median(res[c][1]), statistics.median(res[c][2])
        best = 1 if t1 <= t2 else 2
        ratio = min(t1, t2) / o
        want = 2.0 if kind == "train" else 5.0
        name = f"{kind} {body}" + (f" batch {copies}" if kind == "train" else f" {copies} copies")
        met = ratio >= want
        if kind == "train":
            rate = flops[body] / o
            frac = rate / PEAK
            met = met and frac >= 0.5
            if ratio < want:
                short.append(f"{name}: {ratio:.2f}x < {want:.0f}x")
            if frac < 0.5:
                short.append(f"{name}: {frac:.0%} of peak < 50%")
            perf = f"{rate / 1e9:.0f} | {frac:.0%}"
        else:
            if ratio < want:
                short.append(f"{name}: {ratio:.2f}x < {want:.0f}x")
            perf = "- | -"
        lines.append(f"| {name} | {o1 * 1e3:.2f} | {o2 * 1e3:.2f} | {t1 * 1e3:.2f} | {t2 * 1e3:.2f} | "
                     f"{ratio:.2f}x ({best} vs {ob} thr) | {want:.0f}x | {'yes' if met else '**no**'} | "
                     f"{perf} | {rss[c][f'odm{ob}']:.0f} / {rss[c][best]:.0f} |")
    meta = (f"torch {info['version']}, BLAS loaded (from its /proc/PID/maps): {', '.join(sorted(blas))}; "
            f"{args.rounds} alternating rounds, medians; train FLOPs (3 x forward products): "
            + ", ".join(f"{b} {f / 1e9:.1f} GFLOP" for b, f in flops.items())
            + f"; peak {PEAK / 1e9:.0f} GFLOP/s = {CORES} cores x {FLOPS_PER_CYCLE} FLOPs/cycle x "
            f"{GHZ} GHz; load average at start {' '.join(load)}, at end {' '.join(load_end)}")
    table = "\n".join(lines) + f"\n\n{meta}\n"
    table += ("\nBelow target: " + "; ".join(short) + "\n") if short else "\nAll targets met.\n"
    vl = ["| act, odm on 1 thread | ActingNetwork (ms) | same, re-encoding every step (ms) | training graph's forward (ms) "
          "| graph MiB: ActingNetwork / training graph | peak RSS MiB: ActingNetwork / training graph |",
          "|---|---:|---:|---:|---:|---:|"]
    for c in variants:
        _, body, copies = c
        med = {v: statistics.median(variants[c][v]) * 1e3 for v in variants[c]}
        vl.append(f"| {body} {copies} copies | {med['']:.2f} | {med['_reencode']:.2f} | {med['_graph']:.2f} | "
                  f"{variant_mem[(c, '')][1]:.1f} / {variant_mem[(c, '_graph')][1]:.1f} | "
                  f"{variant_mem[(c, '')][0]:.0f} / {variant_mem[(c, '_graph')][0]:.0f} |")
    table += "\n" + "\n".join(vl) + "\n"
    print(table)
    if args.update_doc:
        replace_section(args.update_doc, "model", table)


if __name__ == "__main__":
    main()
