#!/usr/bin/env bash
# MetaMorph on the 100 Unimal training bodies at once (flat ground), the runs behind
# docs/baselines.md's MetaMorph row (issue 17, point 4). Resumable: a seed whose run folder holds a
# checkpoint continues from it (bit for bit) up to the budget; a finished seed is skipped.
#
#   scripts/metamorph_results.sh [OUT_DIR] [STEPS]
#
# Environment: ODM (default build/release/examples/odm), UNIMAL (default ../shared/data/unimal-100),
# SEEDS (default "0 1 2"), THREADS (default 2), EXTRA (more `odm train` flags, e.g. a scaled budget:
# "--steps-per-env 256 --minibatch 1024"). The preset is MetaMorph's (metamorph: 32 copies x 2560
# steps, minibatch 5120, 8 epochs, lr 3e-4 cosine, value clipping) and its model (128, 5 layers,
# ffn 1024) unless EXTRA changes them; MetaMorph itself trained 100M steps.
# Writes OUT_DIR/seed-<s>/ (odm train's run folder) and OUT_DIR/summary.md: per body the mean of
# its last 10 training episodes for each seed, and their mean +- std over seeds and bodies.
set -euo pipefail
out="${1:-runs/metamorph-unimal}"
steps="${2:-819200}"
odm="${ODM:-build/release/examples/odm}"
unimal="${UNIMAL:-../shared/data/unimal-100}"
seeds="${SEEDS:-0 1 2}"
threads="${THREADS:-2}"
extra="${EXTRA:-}"
mkdir -p "$out"
for s in $seeds; do
  dir="$out/seed-$s"
  start=$(date +%s)
  if [[ -f "$dir/checkpoint.safetensors" ]]; then
    # shellcheck disable=SC2086
    "$odm" train --resume "$dir/checkpoint.safetensors" --out "$dir" --steps "$steps" --threads "$threads"
  else
    # shellcheck disable=SC2086
    "$odm" train --algo metamorph --unimal "$unimal" --seed "$s" --steps "$steps" --threads "$threads" \
      --out "$dir" $extra
  fi
  echo "seed $s: $(( $(date +%s) - start )) s wall" | tee -a "$out/wall_times.txt"
done
/usr/bin/python3 - "$out" $seeds <<'PY'
import csv, os, statistics, sys
out, seeds = sys.argv[1], sys.argv[2:]
names = {}
per_seed = {}
for s in seeds:
    d = os.path.join(out, f"seed-{s}")
    if not os.path.exists(os.path.join(d, "episodes.csv")):
        continue
    with open(os.path.join(d, "bodies.csv")) as f:
        names = {int(r["body"]): r["name"] for r in csv.DictReader(f)}
    last = {}
    steps = 0
    with open(os.path.join(d, "episodes.csv")) as f:
        for r in csv.DictReader(f):
            last.setdefault(int(r["body"]), []).append(float(r["return"]))
            steps = max(steps, int(r["total_timesteps"]))
    per_seed[s] = ({b: statistics.mean(v[-10:]) for b, v in last.items()}, steps)
lines = ["| body | " + " | ".join(f"seed {s}" for s in per_seed) + " |",
         "|---|" + "---|" * len(per_seed)]
for b in sorted(names):
    cells = [f"{per_seed[s][0][b]:.1f}" if b in per_seed[s][0] else "-" for s in per_seed]
    lines.append(f"| {names[b]} | " + " | ".join(cells) + " |")
means = [statistics.mean(v[0].values()) for v in per_seed.values() if v[0]]
summary = (f"MetaMorph, 100 Unimal bodies at once, flat ground; budget per seed: "
           + ", ".join(f"seed {s}: {v[1]} steps" for s, v in per_seed.items())
           + f"\nmean over bodies of each body's last 10 training returns: "
           + (f"{statistics.mean(means):.1f} +- {statistics.pstdev(means):.1f} over {len(means)} seed(s)"
              if means else "no episodes yet") + "\n\n")
open(os.path.join(out, "summary.md"), "w").write(summary + "\n".join(lines) + "\n")
print(summary.strip())
PY
