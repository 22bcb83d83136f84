#!/usr/bin/python3
"""Pretraining throughput: `odm pretrain` against the PyTorch re-implementation (issue 15, item 6).

For each preset (default: the small model at batch 32; paper: the paper's model at batch 64) and
body shape (hopper K 3 n 2 m 1 x 5; Unimal 12 limbs x 52 features, 2 slots: the benchmark bodies of
tests/support/model_bodies.hpp):
  odm      `odm pretrain` on a dataset of that shape (pretrain_fixture_datasets --shapes), one stage
           of --batches batches; samples/s is the median of progress.csv's samples_per_second rows
           after the first (sampling, the model's inputs, forward, backward, clipping, AdamW);
  PyTorch  tests/torch/check_model_golden.py's Odm in float32 with torch.optim.AdamW: forward,
           the same loss (imitation MSE + eta_p x state MSE over every step), backward,
           clip_grad_norm_(1.0), step, on one fixed batch (no sampler: PyTorch's side does less).
Both at 1 kernel thread (ODM_NUM_THREADS, torch.set_num_threads and OPENBLAS_NUM_THREADS); the
PyTorch process refuses the reference BLAS (benchmarks/torch_blas.py) and prints the one it loaded.

    /usr/bin/python3 benchmarks/compare_pretrain.py build/release/examples/odm build/release/tests/pretrain_fixture_datasets
"""
import csv
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
sys.path.insert(0, os.path.join(HERE, "..", "tests", "torch"))
import compare_model  # noqa: E402
import torch_blas  # noqa: E402

PRESETS = {
    "default": ({"width": "64", "encoder_layers": "2", "encoder_ffn": "256", "time_layers": "2", "time_ffn": "256"}, 32),
    "paper": ({"width": "128", "encoder_layers": "5", "encoder_ffn": "1024", "time_layers": "3", "time_ffn": "1024"}, 64),
}


def torch_worker(preset, body, min_time):
    import torch
    from check_model_golden import Odm
    blas = torch_blas.require_fast_blas()
    torch.set_num_threads(1)
    torch.manual_seed(0)
    sizes, batch = PRESETS[preset]
    om, am, x = compare_model.masks(body)
    meta = dict({"layout": "interleaved", "timestep_buckets": "1000", "token_hidden": "", "prompt": "1",
                 "refine_action": "1", "refine_state": "1"}, **sizes)
    model = Odm(meta, {body: (om.shape[0], om.shape[1], am.shape[1], x)})
    data = compare_model.inputs(body, batch, om, am, x)
    K, m = om.shape[0], am.shape[1]
    opt = torch.optim.AdamW(model.parameters(), lr=1e-4, weight_decay=0.01)
    y0 = model(body, *data)
    ta, tsn = torch.randn(y0.shape[0], K * m), torch.randn(y0.shape[0], y0.shape[1] - K * m - 1)

    def step():
        opt.zero_grad(set_to_none=True)
        y = model(body, *data)
        loss = torch.nn.functional.mse_loss(y[:, :K * m], ta) + 0.1 * torch.nn.functional.mse_loss(y[:, K * m + 1:], tsn)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
        opt.step()
    step()
    times, t_end = [], time.perf_counter() + min_time
    while len(times) < 3 or time.perf_counter() < t_end:
        t0 = time.perf_counter()
        step()
        times.append(time.perf_counter() - t0)
    print(json.dumps({"samples_per_second": batch / statistics.median(times), "blas": blas, "steps": len(times)}))


def odm_run(odm, data, preset, body, batches, work):
    _, batch = PRESETS[preset]
    cfg = os.path.join(work, f"{preset}-{body}.cfg")
    with open(cfg, "w") as f:
        f.write(f"preset = {preset}\nlog_every = 2\nvalidate_every = 1000000\ncheckpoint_every = 1000000\n"
                f"validation_batches = 1\n[stage {body}]\nbudget = {batches * batch} samples\n"
                f"dataset = {data}/{body}-like.hdf5 expert\n")
    out = os.path.join(work, f"run-{preset}-{body}")
    env = dict(os.environ, ODM_NUM_THREADS="1")
    subprocess.run([odm, "pretrain", "--config", cfg, "--out", out, "--overwrite"], env=env, check=True,
                   stdout=subprocess.DEVNULL)
    with open(os.path.join(out, "progress.csv")) as f:
        rows = [float(r["samples_per_second"]) for r in csv.DictReader(f)]
    return statistics.median(rows[1:] if len(rows) > 1 else rows)


def main():
    if len(sys.argv) == 5 and sys.argv[1] == "--torch-worker":
        return torch_worker(sys.argv[2], sys.argv[3], float(sys.argv[4]))
    odm, make = sys.argv[1], sys.argv[2]
    batches = int(sys.argv[3]) if len(sys.argv) > 3 else 20
    load = open("/proc/loadavg").read().split()[:3]
    with tempfile.TemporaryDirectory() as work:
        subprocess.run([make, work, "40", "--shapes"], check=True, stdout=subprocess.DEVNULL)
        print("| preset | body | batch | odm samples/s | PyTorch samples/s | odm / PyTorch |")
        print("|---|---|---:|---:|---:|---:|")
        blas = ""
        for preset in ("default", "paper"):
            for body in ("hopper", "unimal"):
                n = batches if preset == "default" else max(4, batches // 4)
                o = odm_run(odm, work, preset, body, n, work)
                env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")
                r = json.loads(subprocess.run([sys.executable, __file__, "--torch-worker", preset, body, "5"], env=env,
                                              check=True, capture_output=True, text=True).stdout)
                blas = r["blas"]
                print(f"| {preset} | {body} | {PRESETS[preset][1]} | {o:.1f} | {r['samples_per_second']:.1f} | "
                      f"{o / r['samples_per_second']:.2f}x |", flush=True)
    print(f"\n1 kernel thread each; PyTorch's BLAS: {blas}; load average at start {' '.join(load)}, at end "
          f"{' '.join(open('/proc/loadavg').read().split()[:3])}")


if __name__ == "__main__":
    main()
