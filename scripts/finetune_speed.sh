#!/usr/bin/env bash
# Finetuning throughput from real `odm finetune` runs (issue 16, point 6): hopper and a few Unimal
# bodies at once, 32 copies, the tuned preset from scratch (model small), a few iterations each;
# prints one markdown row per run: environment steps/s with updates (the run's steps over its
# rollout + update time) and the shares of that time in the environment's step (physics and the
# normalising wrappers), in acting (the policy's forward, sampling, the bootstrap values), in the
# rest of the rollout, and in the update, from the run's timing.csv (odm finetune writes it).
#
#   scripts/finetune_speed.sh [OUT_DIR]
#
# Environment: ODM (default build/release/examples/odm), ITERATIONS (default 3), THREADS (kernel
# threads, default 1), UNIMAL (a folder of Unimal bodies, default ../shared/data/unimal-100/xml)
# and UNIMAL_BODIES (how many of it, sorted by name, default 4).
set -euo pipefail
out="${1:-runs/finetune-speed}"
odm="${ODM:-build/release/examples/odm}"
iterations="${ITERATIONS:-3}"
threads="${THREADS:-1}"
unimal="${UNIMAL:-../shared/data/unimal-100/xml}"
count="${UNIMAL_BODIES:-4}"
[ -x "$odm" ] || { echo "finetune_speed: no odm at $odm (build odm_trainer)"; exit 1; }
[ -d "$unimal" ] || { echo "finetune_speed: no Unimal bodies in $unimal"; exit 1; }
mkdir -p "$out"
list="$(ls "$unimal"/*.xml | sort | head -"$count" | paste -sd,)"
steps=$((iterations * 32 * 256))
common=(--envs 32 --steps "$steps" --eval-episodes 0 --checkpoint-every 100000000 --threads "$threads" --overwrite)
echo "load average before: $(cut -d' ' -f1-3 /proc/loadavg)"
"$odm" finetune --body hopper "${common[@]}" --out "$out/hopper" > "$out/hopper.log" 2>&1
echo "load average after hopper: $(cut -d' ' -f1-3 /proc/loadavg)"
"$odm" finetune --unimal "$list" "${common[@]}" --out "$out/unimal" > "$out/unimal.log" 2>&1
echo "load average after unimal: $(cut -d' ' -f1-3 /proc/loadavg)"
python3 - "$out" "$count" "$threads" <<'PY'
import csv, sys
out, count, threads = sys.argv[1], sys.argv[2], sys.argv[3]
print("| run | iterations | env steps | steps/s with updates | environment | acting | rest of the rollout | updates |")
print("|---|---:|---:|---:|---:|---:|---:|---:|")
for name, label in (("hopper", "hopper, 32 copies"), ("unimal", f"Unimal, {count} bodies at once, 32 copies")):
    rows = list(csv.DictReader(open(f"{out}/{name}/timing.csv")))
    part = {k: sum(float(r[k]) for r in rows) for k in ("rollout_seconds", "env_seconds", "acting_seconds", "update_seconds")}
    total = part["rollout_seconds"] + part["update_seconds"]
    steps = int(rows[-1]["total_timesteps"])
    share = lambda s: f"{100 * s / total:.1f}% ({s:.1f} s)"
    rest = part["rollout_seconds"] - part["env_seconds"] - part["acting_seconds"]
    print(f"| {label} | {len(rows)} | {steps} | {steps / total:.0f} | {share(part['env_seconds'])} | "
          f"{share(part['acting_seconds'])} | {share(rest)} | {share(part['update_seconds'])} |")
print(f"\n{threads} kernel thread(s); per iteration 32 x 256 steps, 5 epochs of 32 minibatches of 256.")
PY
