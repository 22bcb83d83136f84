#!/usr/bin/env bash
# The runs behind docs/baselines.md's Decision Transformer table (issue 17, point 4): DT trained
# offline on the pioneers' hopper, halfcheetah and walker2d datasets (medium, medium-replay,
# medium-expert) at 3 seeds, each evaluated for EPISODES deterministic episodes conditioned on
# the DT code's two targets per body, then the table: D4RL-normalised scores with our own expert
# and random levels' mean returns as the bounds (100 (R - random) / (expert - random)), beside
# the DT paper's figures.
#
#   scripts/dt_results.sh DATA_DIR [OUT_DIR] [STEPS]
#
# DATA_DIR holds <body>/<level>.hdf5 (scripts/pioneers.sh). STEPS: updates per run (default
# 100000, the DT code's 10 x 10k). Resumable: a finished run or evaluation is skipped, an
# unfinished run continues from its checkpoint (bit for bit), so the script can be killed and
# started again. Environment: ODM (default build/release/examples/odm), SEEDS (default "0 1 2"),
# BODIES, LEVELS, EPISODES (default 100), THREADS (default 1), TARGETS (both, or high: only the
# DT code's higher target), WARMUP (default 10000, or STEPS / 10
# when STEPS < 100000: a shortened run keeps the warm-up's share of the DT code's recipe).
set -euo pipefail
data="$(cd "$1" && pwd)"
out="${2:-runs/dt-results}"
steps="${3:-100000}"
odm="${ODM:-build/release/examples/odm}"
seeds="${SEEDS:-0 1 2}"
bodies="${BODIES:-hopper halfcheetah walker2d}"
levels="${LEVELS:-medium medium-replay medium-expert}"
episodes="${EPISODES:-100}"
threads="${THREADS:-1}"
which_targets="${TARGETS:-both}"
warmup="${WARMUP:-$(( steps < 100000 ? (steps / 10 > 0 ? steps / 10 : 1) : 10000 ))}"
mkdir -p "$out"
targets() {  # the DT code's evaluation targets (gym/experiment.py)
  local t
  case "$1" in hopper) t="3600 1800" ;; halfcheetah) t="12000 6000" ;; walker2d) t="5000 2500" ;; esac
  if [ "$which_targets" = high ]; then echo "${t%% *}"; else echo "$t"; fi
}
for body in $bodies; do
  for level in $levels; do
    file="$data/$body/$level.hdf5"
    [ -f "$file" ] || { echo "skipping $body $level: no $file"; continue; }
    for seed in $seeds; do
      run="$out/$body-$level-s$seed"
      ckpt="$run/checkpoint.safetensors"
      done_steps=0
      [ -f "$run/progress.csv" ] && done_steps=$(tail -n 1 "$run/progress.csv" | cut -d, -f1 | grep -E '^[0-9]+$' || echo 0)
      start=$(date +%s)
      if [ -f "$ckpt" ] && [ "$done_steps" -ge "$steps" ]; then
        :
      elif [ -f "$ckpt" ]; then
        echo "== $body $level seed $seed: resuming at $done_steps of $steps"
        "$odm" train --algo dt --resume "$ckpt" --out "$run" --steps "$steps" --threads "$threads" > "$run/train-resumed.log" 2>&1
      else
        echo "== $body $level seed $seed: $steps updates"
        mkdir -p "$run"
        "$odm" train --algo dt --dataset "$file" --body "$body" --out "$run" --steps "$steps" --warmup "$warmup" \
          --seed "$seed" --threads "$threads" --overwrite > "$run/train.log" 2>&1
      fi
      echo "$(( $(date +%s) - start ))" >> "$run/train_seconds.txt"
      for target in $(targets "$body"); do
        [ -s "$run/eval-$target.json" ] && continue
        start=$(date +%s)
        "$odm" eval --algo dt --checkpoint "$ckpt" --target-return "$target" --episodes "$episodes" --envs 10 \
          --seed 12345 --json > "$run/eval-$target.json.tmp"
        mv "$run/eval-$target.json.tmp" "$run/eval-$target.json"
        echo "$target $(( $(date +%s) - start ))" >> "$run/eval_seconds.txt"
      done
    done
  done
done

# The table. Bounds: the mean episode return of our random and expert levels (odm dataset info).
/usr/bin/python3 - "$data" "$out" "$odm" "$steps" "$episodes" "$seeds" "$bodies" "$levels" <<'PY'
import json, os, statistics, subprocess, sys
data, out, odm, steps, episodes, seeds, bodies, levels = sys.argv[1:]
paper = {"halfcheetah": {"medium": 42.6, "medium-replay": 36.6, "medium-expert": 86.8},
         "hopper": {"medium": 67.6, "medium-replay": 82.7, "medium-expert": 107.6},
         "walker2d": {"medium": 74.0, "medium-replay": 66.6, "medium-expert": 108.1}}
targets = {"hopper": (3600, 1800), "halfcheetah": (12000, 6000), "walker2d": (5000, 2500)}

def level_return(body, level):
    text = subprocess.run([odm, "dataset", "info", os.path.join(data, body, level + ".hdf5")],
                          check=True, capture_output=True, text=True).stdout
    return float(next(l for l in text.splitlines() if l.startswith("return:")).split()[1])

rows = ["| body | level | target | DT return (mean of seeds) | per seed | normalised (ours) | DT paper (D4RL) | wall s (train + eval) |",
        "|---|---|---:|---:|---|---:|---:|---:|"]
for body in bodies.split():
    lo, hi = level_return(body, "random"), level_return(body, "expert")
    for level in levels.split():
        for target in targets[body]:
            per, secs = [], 0.0
            for seed in seeds.split():
                run = os.path.join(out, f"{body}-{level}-s{seed}")
                f = os.path.join(run, f"eval-{target}.json")
                if not os.path.exists(f):
                    continue
                per.append(json.load(open(f))["mean_return"])
                for name in ("train_seconds.txt", "eval_seconds.txt"):
                    p = os.path.join(run, name)
                    if os.path.exists(p):
                        secs += sum(float(l.split()[-1]) for l in open(p) if l.strip())
            if not per:
                continue
            mean = statistics.mean(per)
            norm = [100 * (r - lo) / (hi - lo) for r in per]
            sd = f" +- {statistics.pstdev(norm):.1f}" if len(norm) > 1 else ""
            rows.append(f"| {body} | {level} | {target} | {mean:.1f} | {', '.join(f'{r:.1f}' for r in per)} | "
                        f"{statistics.mean(norm):.1f}{sd} | {paper[body][level]} | {secs:.0f} |")
    rows.append(f"| {body} bounds | random {lo:.1f}, expert {hi:.1f} | | | | | | |")
table = "\n".join(r for r in rows if r is not None)
meta = (f"\n\n{steps} updates per run (batch 64, K 20), seeds {seeds}, {episodes} deterministic episodes per "
        f"target (10 copies, seed 12345); normalised = 100 (R - random) / (expert - random) with our levels' mean returns.\n")
open(os.path.join(out, "table.md"), "w").write(table + meta)
print(table + meta)
PY
