#!/usr/bin/env python3
"""A/B of two builds of odm's threaded benchmarks on this machine, rounds interleaved.

    python3 benchmarks/compare_builds.py BEFORE_DIR AFTER_DIR [--rounds 7]

Each directory holds bench_transformer, bench_env and (optionally) bench_mujoco, built from the
two commits to compare (e.g. copied out of build/release/benchmarks before and after a change).
Every round runs each binary of both builds back to back, alternating which build goes first, so
both see the same machine load; the table gives each metric's median over the rounds and the
median of the per-round ratios after / before (for times, before / after: above 1 is faster).
"""
import argparse
import json
import os
import statistics
import subprocess


def run(binary, filt, env_extra, min_time):
    env = dict(os.environ, **env_extra)
    r = subprocess.run([binary, "--benchmark_format=json", f"--benchmark_filter={filt}",
                        f"--benchmark_min_time={min_time}"],
                       env=env, check=True, capture_output=True, text=True)
    return json.loads(r.stdout)["benchmarks"]


def seconds(b):
    return b["real_time"] * {"ns": 1e-9, "us": 1e-6, "ms": 1e-3, "s": 1.0}[b["time_unit"]]


# (label, binary, filter, environment, extract(benchmarks) -> {metric: (value, higher_is_better)})
def cases(have_mujoco):
    out = []
    for threads in (1, 2):
        out.append((f"transformer, {threads} thread(s)", "bench_transformer", ".", {"ODM_NUM_THREADS": str(threads)},
                    lambda bs, t=threads: {f"block {b['name'].split('/')[1]} x 20, {t} thr (us)":
                                           (seconds(b) * 1e6, False) for b in bs}))
    out.append(("VectorEnv, PlanarReacher", "bench_env", "BM_vector_env/2|BM_vector_env_cheap_body/2|BM_vector_env_speedup", {},
                lambda bs: {k: v for b in bs for k, v in env_metrics(b).items()}))
    if have_mujoco:
        out.append(("VectorEnv, MuJoCo hopper", "bench_mujoco", "BM_vector_speedup/hopper", {},
                    lambda bs: {"hopper x16, 2-thread speedup": (bs[0]["speedup"], True),
                                "hopper x16, steps/s on 2 threads": (bs[0]["steps/s_2_threads"], True),
                                "hopper x16, cores used on 2 threads": (bs[0]["cores_used_2_threads"], True)}))
    return out


def env_metrics(b):
    name = b["name"]
    if name.startswith("BM_vector_env_speedup"):
        return {"reacher x16, 2-thread speedup": (b["speedup"], True),
                "reacher x16, ideal speedup (peer)": (b["ideal_speedup"], True)}
    if name.startswith("BM_vector_env_cheap_body"):
        return {"cheap body x16 step, 2 thr (us)": (seconds(b) * 1e6, False)}
    return {"reacher x16 step, 2 thr (us)": (seconds(b) * 1e6, False)}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("before")
    ap.add_argument("after")
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--min-time", type=float, default=0.3)
    a = ap.parse_args()
    have_mujoco = all(os.path.exists(os.path.join(d, "bench_mujoco")) for d in (a.before, a.after))
    values = {}  # metric -> {"before": [...], "after": [...]}
    better = {}
    for r in range(a.rounds):
        order = ("before", "after") if r % 2 == 0 else ("after", "before")
        for label, binary, filt, env, extract in cases(have_mujoco):
            for side in order:
                d = a.before if side == "before" else a.after
                got = extract(run(os.path.join(d, binary), filt, env, a.min_time))
                for k, (v, hib) in got.items():
                    values.setdefault(k, {"before": [], "after": []})[side].append(v)
                    better[k] = hib
        print(f"round {r + 1}/{a.rounds} done", flush=True)
    print("| metric | before (median) | after (median) | ratio (median of rounds; > 1: after better) |")
    print("|---|---:|---:|---:|")
    for k, v in values.items():
        ratios = [(y / x) if better[k] else (x / y) for x, y in zip(v["before"], v["after"])]
        print(f"| {k} | {statistics.median(v['before']):.4g} | {statistics.median(v['after']):.4g} | "
              f"{statistics.median(ratios):.3f} |")
    print(f"\n{a.rounds} interleaved rounds, min_time {a.min_time} s per benchmark; load average "
          f"{os.getloadavg()[0]:.1f} at the end")


if __name__ == "__main__":
    main()
