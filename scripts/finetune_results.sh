#!/usr/bin/env bash
# The runs behind docs/finetuning.md's results table (issue 16, point 5): on hopper and walker2d,
# ODM finetuned from a pretraining checkpoint vs ODM from scratch (wo pretrain) vs PPO-MLP
# (odm train, the body's shipped settings), at the same step budget, 3 seeds, then 100
# deterministic evaluation episodes of each final checkpoint (mean +- std), with every run's wall
# time. Resumable: a finished run (its log says "done") is skipped, an interrupted one continues
# from its checkpoint (--resume, exact), so the script can be killed and started again.
#
#   scripts/finetune_results.sh PRETRAINED.safetensors [OUT_DIR] [STEPS]
#
# PRETRAINED: an `odm pretrain` checkpoint whose bodies include hopper and walker2d (a body it
# lacks is finetuned with fresh modules on its backbone, and the table says so).
# Environment: ODM (default build/release/examples/odm), SEEDS (default "0 1 2"), BODIES (default
# "hopper walker2d"), PRESET (default tuned), THREADS (default 1), EPISODES (default 100).
# The Unimal row (ODM on all the training bodies at once, `odm finetune --unimal`, from a
# pretraining checkpoint with Unimal modules vs wo pretrain): UNIMAL (the folder or list of
# bodies; default ../shared/data/unimal-100/xml, the 100 training bodies; "none" leaves the row
# out), UNIMAL_PRETRAINED (default PRETRAINED; without bodies.unimal.* its Unimal modules start
# fresh, and the log says so), UNIMAL_STEPS (default STEPS), UNIMAL_ENVS (default 32, MetaMorph's
# copies), UNIMAL_EPISODES (deterministic episodes a body at the start and the end, default 10:
# 100 bodies x 100 episodes of up to 1000 steps would outlast the training).
set -euo pipefail
pre="$(cd "$(dirname "$1")" && pwd)/$(basename "$1")"
out="${2:-runs/finetune-results}"
steps="${3:-200000}"
odm="${ODM:-build/release/examples/odm}"
seeds="${SEEDS:-0 1 2}"
bodies="${BODIES-hopper walker2d}"  # BODIES="": the Unimal row alone
preset="${PRESET:-tuned}"
threads="${THREADS:-1}"
episodes="${EPISODES:-100}"
mkdir -p "$out"

run() {  # run DIR COMMAND ARGS...: one training run, timed, resumable
  local dir="$1" command="$2"; shift 2
  if grep -q '^done at step' "$dir/log.txt" 2>/dev/null; then return 0; fi
  if [ -f "$dir/checkpoint.safetensors" ]; then
    echo "== resuming $dir"
    # odm train needs the body again on resume; odm finetune reads everything from the checkpoint
    local again=()
    [ "$command" = train ] && again=("$@")
    nice "$odm" "$command" "${again[@]}" --resume "$dir/checkpoint.safetensors" --out "$dir" 2>&1 | tee -a "$dir/log.txt"
  else
    mkdir -p "$dir"
    echo "== $dir"
    /usr/bin/time -f "wall %e s" nice "$odm" "$command" "$@" --out "$dir" 2>&1 | tee "$dir/log.txt"
  fi
}
evaluate() {  # evaluate DIR: 100 deterministic episodes of the final checkpoint, as JSON
  local dir="$1"
  [ -s "$dir/eval.json" ] || "$odm" eval --checkpoint "$dir/checkpoint.safetensors" --episodes "$episodes" --json > "$dir/eval.json"
}

unimal="${UNIMAL:-../shared/data/unimal-100/xml}"
upre="${UNIMAL_PRETRAINED:-$1}"
[ "$unimal" = none ] || upre="$(cd "$(dirname "$upre")" && pwd)/$(basename "$upre")"
usteps="${UNIMAL_STEPS:-$steps}"
uenvs="${UNIMAL_ENVS:-32}"
uepisodes="${UNIMAL_EPISODES:-10}"

for body in $bodies; do
  for seed in $seeds; do
    run "$out/$body/odm-seed$seed" finetune --body "$body" --from "$pre" --preset "$preset" --steps "$steps" \
      --seed "$seed" --threads "$threads"
    run "$out/$body/wo-pretrain-seed$seed" finetune --body "$body" --preset "$preset" --steps "$steps" \
      --seed "$seed" --threads "$threads"
    run "$out/$body/ppo-mlp-seed$seed" train --body "$body" --steps "$steps" --seed "$seed"
    for kind in odm wo-pretrain ppo-mlp; do evaluate "$out/$body/$kind-seed$seed"; done
  done
done

if [ "$unimal" != none ]; then
  for seed in $seeds; do
    run "$out/unimal/odm-seed$seed" finetune --unimal "$unimal" --from "$upre" --preset "$preset" --steps "$usteps" \
      --envs "$uenvs" --eval-episodes "$uepisodes" --seed "$seed" --threads "$threads"
    run "$out/unimal/wo-pretrain-seed$seed" finetune --unimal "$unimal" --preset "$preset" --steps "$usteps" \
      --envs "$uenvs" --eval-episodes "$uepisodes" --seed "$seed" --threads "$threads"
  done
fi

# The table: mean over seeds of each run's 100-episode mean (and the std across seeds), the first
# iteration's training return (the pretrained start) and the mean wall time.
python3 - "$out" "$steps" "$bodies" "$seeds" "$unimal" "$usteps" "$uepisodes" <<'PY'
import csv, json, os, re, statistics, sys
out, steps, bodies, seeds = sys.argv[1], sys.argv[2], sys.argv[3].split(), sys.argv[4].split()
unimal, usteps, uepisodes = sys.argv[5], sys.argv[6], sys.argv[7]
def first_return(d):
    try:
        rows = list(csv.DictReader(open(os.path.join(d, "progress.csv"))))
        return float(rows[0]["rollout/ep_rew_mean"])
    except Exception:
        return float("nan")
def wall(d):
    m = re.findall(r"^wall ([0-9.]+) s", open(os.path.join(d, "log.txt")).read(), re.M)
    return float(m[-1]) if m else float("nan")
print(f"| body | run | return (100 det. episodes, mean +- std over {len(seeds)} seeds) | first iteration's training return | wall time (s, mean) |")
print("|---|---|---|---|---|")
for body in bodies:
    for kind in ["odm", "wo-pretrain", "ppo-mlp"]:
        dirs = [os.path.join(out, body, f"{kind}-seed{s}") for s in seeds]
        means = [json.load(open(os.path.join(d, "eval.json")))["mean_return"] for d in dirs if os.path.exists(os.path.join(d, "eval.json"))]
        if not means:
            continue
        sd = statistics.stdev(means) if len(means) > 1 else 0.0
        firsts = [first_return(d) for d in dirs]
        walls = [wall(d) for d in dirs]
        print(f"| {body} | {kind} | {statistics.mean(means):.1f} +- {sd:.1f} | {statistics.mean(firsts):.1f} | {statistics.mean(walls):.0f} |")
def bodies_eval(d, last):  # a many-body run: the mean over bodies of each body's mean return
    try:
        rows = list(csv.DictReader(open(os.path.join(d, "evaluations.csv"))))
    except Exception:
        return float("nan"), 0
    if not rows:
        return float("nan"), 0
    it = max(int(r["iteration"]) for r in rows) if last else 0
    per = {}
    for r in rows:
        if int(r["iteration"]) == it:
            per.setdefault(r["body"], []).append(float(r["return"]))
    return statistics.mean(statistics.mean(v) for v in per.values()), len(per)
if unimal != "none":
    for kind in ["odm", "wo-pretrain"]:
        dirs = [os.path.join(out, "unimal", f"{kind}-seed{s}") for s in seeds]
        done = [d for d in dirs if os.path.exists(os.path.join(d, "log.txt")) and "done at step" in open(os.path.join(d, "log.txt")).read()]
        if not done:
            continue
        ends = [bodies_eval(d, True) for d in done]
        starts = [bodies_eval(d, False)[0] for d in done]
        means = [e[0] for e in ends]
        sd = statistics.stdev(means) if len(means) > 1 else 0.0
        walls = [wall(d) for d in done]
        print(f"| unimal ({ends[0][1]} bodies at once, {uepisodes} det. episodes a body; start {statistics.mean(starts):.1f}) | {kind} | "
              f"{statistics.mean(means):.1f} +- {sd:.1f} ({len(done)} seeds) | {statistics.mean(first_return(d) for d in done):.1f} | "
              f"{statistics.mean(walls):.0f} |")
print(f"\nbudget: {steps} steps per run ({usteps} on Unimal); seeds {' '.join(seeds)}")
PY
