#!/usr/bin/env bash
# docs/scaling.md's measurements: PPO throughput of `odm train` on one process and under
# mpirun -np 2 (and -np 4 oversubscribed, a correctness check only) on this machine, with the
# same global work: hopper, 8 copies x 512 steps, minibatch 64, 10 epochs, 4 iterations.
# Usage: scripts/scaling.sh [build folder]   (prints one line per configuration)
set -euo pipefail
cd "$(dirname "$0")/.."
build="${1:-build/release}"
odm="$build/examples/odm"
work="$(mktemp -d)"; trap 'rm -rf "$work"' EXIT
common=(--body hopper --envs 8 --steps-per-env 512 --minibatch 64 --epochs 10 --steps 16384)
line() {  # label, log
  local fps roll upd bytes
  fps=$(tail -1 "$work/$2/progress.csv" | cut -d, -f3)
  roll=$(grep -o 'rollouts [0-9.]* s' "$work/$2.log" | awk '{print $2}')
  upd=$(grep -o 'updates [0-9.]* s' "$work/$2.log" | awk '{print $2}')
  bytes=$(grep -o '[0-9]* bytes per gradient collective' "$work/$2.log" | awk '{print $1}' || true)
  echo "$1: steps/s $fps, rollouts ${roll} s, updates ${upd} s, bytes per collective ${bytes:-0}; load $(cut -d' ' -f1-3 /proc/loadavg)"
}
"$odm" train "${common[@]}" --threads 2 --shards 2 --out "$work/r1t2" > "$work/r1t2.log"; line "1 rank x 2 threads" r1t2
"$odm" train "${common[@]}" --threads 1 --shards 2 --out "$work/r1t1" > "$work/r1t1.log"; line "1 rank x 1 thread" r1t1
bash tests/dist/mpirun.sh 2 "$odm" train "${common[@]}" --threads 1 --out "$work/r2" > "$work/r2.log"; line "2 ranks x 1 thread" r2
bash tests/dist/mpirun.sh 4 "$odm" train "${common[@]}" --threads 1 --out "$work/r4" > "$work/r4.log"; line "4 ranks x 1 thread (oversubscribed)" r4
# Informational: on hopper the runs agree to rounding only at first (contacts amplify it; docs/scaling.md).
python3 tests/dist/compare_checkpoints.py "$work/r2/checkpoint.safetensors" "$work/r1t1/checkpoint.safetensors" 1e-3 | sed 's/^/2 ranks vs 1 rank, 2 shards: /' || true
"$odm" train "${common[@]}" --threads 1 --shards 4 --out "$work/r1s4" > "$work/r1s4.log"
python3 tests/dist/compare_checkpoints.py "$work/r4/checkpoint.safetensors" "$work/r1s4/checkpoint.safetensors" 1e-3 | sed 's/^/4 ranks vs 1 rank, 4 shards: /' || true
