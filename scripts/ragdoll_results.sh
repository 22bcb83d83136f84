#!/usr/bin/env bash
# PPO-MLP on the ragdoll walker against Random (issue 18's check; docs/worlds.md, design record
# 0072). Resumable: a seed whose run folder holds a checkpoint continues from it up to the budget
# (bit for bit); a seed whose evaluation exists is skipped. Runs nice'd.
#
#   scripts/ragdoll_results.sh [OUT_DIR] [STEPS]
#
# Environment: ODM (default build/release/examples/odm), SEEDS (default "0 1 2"), THREADS
# (default 2), NICE (default 10). Settings: the body's shipped file
# (examples/trainer/settings/ragdoll.cfg: SB3's PPO defaults, normalised observations and rewards).
# After training, each seed's policy plays 100 evaluation episodes (odm eval, seed 12345), and so
# does Random (uniform actions) once; OUT_DIR/summary.md holds the table.
set -euo pipefail
out="${1:-runs/ragdoll}"
steps="${2:-300000}"
odm="${ODM:-build/release/examples/odm}"
seeds="${SEEDS:-0 1 2}"
threads="${THREADS:-2}"
nice_level="${NICE:-10}"
mkdir -p "$out"
run() { nice -n "$nice_level" "$odm" "$@"; }
if [[ ! -f "$out/random.eval.log" ]]; then
  run eval --algo random --body ragdoll --episodes 100 --seed 12345 > "$out/random.eval.log.tmp"
  mv "$out/random.eval.log.tmp" "$out/random.eval.log"
fi
for s in $seeds; do
  dir="$out/seed-$s"
  [[ -f "$dir.eval.log" ]] && continue
  start=$(date +%s)
  if [[ -f "$dir/checkpoint.safetensors" ]]; then
    run train --body ragdoll --resume "$dir/checkpoint.safetensors" --out "$dir" --steps "$steps" \
      --threads "$threads" \
      >> "$dir.train.log" 2>&1
  else
    rm -rf "$dir"
    run train --body ragdoll --seed "$s" --steps "$steps" --threads "$threads" --out "$dir" \
      > "$dir.train.log" 2>&1
  fi
  echo "seed $s: $(( $(date +%s) - start )) s wall (this invocation), load $(cut -d' ' -f1-3 /proc/loadavg)" \
    | tee -a "$out/wall_times.txt"
  run eval --checkpoint "$dir/checkpoint.safetensors" --episodes 100 --seed 12345 > "$dir.eval.log.tmp"
  mv "$dir.eval.log.tmp" "$dir.eval.log"
done
/usr/bin/python3 - "$out" "$steps" $seeds <<'PY'
import os, re, statistics, sys
out, steps, seeds = sys.argv[1], sys.argv[2], sys.argv[3:]
pat = re.compile(r"return ([-0-9.]+) \+- ([0-9.]+), length ([0-9.]+) \+- ([0-9.]+)")
def read(path):
    if not os.path.exists(path):
        return None
    m = pat.search(open(path).read())
    return tuple(float(v) for v in m.groups()) if m else None
rows = ["| policy | return (100 episodes) | length |", "|---|---:|---:|"]
ppo = []
for s in seeds:
    r = read(os.path.join(out, f"seed-{s}.eval.log"))
    if r:
        ppo.append(r)
        rows.append(f"| PPO-MLP seed {s}, {steps} steps | {r[0]:.2f} +- {r[1]:.2f} | {r[2]:.1f} +- {r[3]:.1f} |")
if ppo:
    rows.append(f"| PPO-MLP, mean over {len(ppo)} seed(s) | {statistics.mean(p[0] for p in ppo):.2f} "
                f"+- {statistics.pstdev([p[0] for p in ppo]):.2f} (over seeds) | "
                f"{statistics.mean(p[2] for p in ppo):.1f} |")
r = read(os.path.join(out, "random.eval.log"))
if r:
    rows.append(f"| Random | {r[0]:.3f} +- {r[1]:.3f} | {r[2]:.1f} +- {r[3]:.1f} |")
rows.append("| paper: PPO / Random (Unity's walker, reward summed over 5 physics steps a decision) "
            "| 265.23 +- 275.32 / 0.55 +- 0.83 | 128.56 / 10.34 |")
open(os.path.join(out, "summary.md"), "w").write("\n".join(rows) + "\n")
print("\n".join(rows))
PY
