#!/usr/bin/env python3
"""Writes docs/results.md from docs/results/<body>.summary files (key=value lines written by
scripts/results.sh): our PPO-MLP evaluation beside rl-baselines3-zoo's and CleanRL's figures at
1M steps (FACTS.md), whether the target is met, steps/s and wall time. Bodies without a summary
are listed as not run."""
import os
import sys

BODIES = ["hopper", "walker2d", "halfcheetah", "ant", "swimmer"]
ZOO = {"hopper": 2410, "halfcheetah": 5819, "walker2d": 3479, "ant": 1327, "swimmer": 282}
CLEANRL = {"hopper": 2383, "walker2d": 2288, "halfcheetah": 1443}
# The target: zoo's figure on hopper and walker2d, CleanRL's on the others (zoo's where
# CleanRL has none).
TARGET = {b: ZOO[b] if b in ("hopper", "walker2d") else CLEANRL.get(b, ZOO[b]) for b in BODIES}


def read_summary(path):
    out = {}
    with open(path) as f:
        for line in f:
            if "=" in line:
                k, v = line.rstrip("\n").split("=", 1)
                out[k] = v.rstrip(",")  # a number cut from "x +- y, length ..." may keep its comma
    return out


def main(folder, md):
    rows, details = [], []
    # <body>.summary is a body's main run; <body>-<variant>.summary another setting of it (listed
    # too, never instead).
    runs = []
    for b in BODIES:
        runs.append((b, b))
        variants = sorted(f[:-len(".summary")] for f in os.listdir(folder)
                          if f.startswith(b + "-") and f.endswith(".summary"))
        runs += [(b, v) for v in variants]
    for b, name in runs:
        path = os.path.join(folder, name + ".summary")
        zoo, clean = ZOO[b], CLEANRL.get(b)
        clean_text = str(clean) if clean is not None else "-"
        if not os.path.exists(path):
            rows.append(f"| {name} | not run | {zoo} | {clean_text} | {TARGET[b]} | not run | - | - |")
            continue
        s = read_summary(path)
        mean, std = float(s["eval_return_mean"]), float(s["eval_return_std"])
        steps = int(s["steps"])
        met = "met" if mean >= TARGET[b] else "not met"
        if steps < 1_000_000:
            met += f" (only {steps} steps)"
        wall = float(s["wall_seconds"])
        rows.append(f"| {name} | {mean:.0f} +- {std:.0f} | {zoo} | {clean_text} | {TARGET[b]} | {met} "
                    f"| {float(s['fps']):.0f} | {wall:.0f} s |")
        details.append(
            f"- {name}: {steps} steps, seed {s['seed']}, settings `{s['config']}`; episode length "
            f"{float(s['eval_length_mean']):.0f} +- {float(s['eval_length_std']):.0f}; training "
            f"{float(s['train_seconds']):.1f} s (rollouts {s['rollout_seconds']} s, updates "
            f"{s['update_seconds']} s), load average before the run {s['load_before']}, "
            f"{s['date']}; learning curve [results/{name}.svg](results/{name}.svg)")
    throughput = "hopper not run"
    hopper = os.path.join(folder, "hopper.summary")
    if os.path.exists(hopper):
        h = read_summary(hopper)
        t = float(h["train_seconds"])
        throughput = (f"hopper: {int(h['steps'])} steps in {t:.1f} s, updates included "
                      f"({float(h['fps']):.0f} steps/s; rollouts {h['rollout_seconds']} s, updates "
                      f"{h['update_seconds']} s): {'met' if t < 180 else 'not met'}")
    text = f"""# Results: PPO-MLP at 1M environment steps

Produced by `scripts/results.sh` (train 1M steps with `odm train --envs 2 --threads 2 --config
scripts/results/<body>.cfg --seed 0`, then `odm eval --episodes 100` deterministic); this file is
rewritten by `scripts/results_table.py` from `docs/results/<body>.summary`. Our bodies are our own
MJCF written from the published Gymnasium v4 facts (examples/mujoco), not Gymnasium's files, so
the comparison is close but not exact. One seed only; zoo's and CleanRL's figures are their
published 1M-step results (CleanRL: mean of 3 seeds). Target: at least zoo's figure on hopper and
walker2d, at least CleanRL's (zoo's where CleanRL has none) on the others.

Steps/s is environment steps per second over the whole run, updates included (2-core shared
machine; other engineers' builds ran at the same time, see the load averages below).

A row `<body>-<variant>` is a second setting of that body (`scripts/results/<body>-<variant>.cfg`),
shown beside the main row, never instead of it (`scripts/results.sh walker2d-sb3 ant-cleanrl
swimmer-cleanrl` reruns them). One seed each: the spread between seeds of PPO
on these bodies is large (zoo and CleanRL average several), so a single met/not met is weak
evidence either way.

Throughput target, 1M hopper steps in under 3 minutes on 2 cores: {throughput}. CleanRL takes
about 25 minutes per 1M steps on a CPU (FACTS.md). Where the time goes: docs/design/0035.

| body | odm PPO-MLP (100 episodes, mean +- std) | zoo | CleanRL | target | reached? | steps/s | wall |
|---|---|---|---|---|---|---|---|
""" + "\n".join(rows) + "\n\n" + "\n".join(details) + "\n"
    with open(md, "w") as f:
        f.write(text)


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit("usage: results_table.py <summary folder> <output.md>")
    main(sys.argv[1], sys.argv[2])
