#!/usr/bin/env bash
# docs/scaling.md's pretraining measurements: `odm pretrain` throughput on one process and under
# mpirun -np 2 (and -np 4 oversubscribed, a correctness check only) on this machine, with the same
# global batch of 64 windows (the paper's), on the reacher fixture data (tests/pretrain_fixture_datasets).
# Prints one line per configuration: samples/s and the time of one batch (mean over the rows after
# the first, which holds the warm-up), the bytes of each gradient collective, the load average.
# Usage: scripts/scaling_pretrain.sh [build folder] [model preset: small|tiny|paper|code] [batches]
set -euo pipefail
cd "$(dirname "$0")/.."
build="${1:-build/release}"; model="${2:-small}"; batches="${3:-30}"
odm="$build/examples/odm"; make="$build/tests/pretrain_fixture_datasets"
work="$(mktemp -d)"; trap 'rm -rf "$work"' EXIT
mkdir -p "$work/data"; "$make" "$work/data" 12 > /dev/null
cat > "$work/run.cfg" <<CFG
model = $model
batch = 64
warmup = 5
validate_every = 100000
checkpoint_every = 100000
log_every = 2
[stage reacher2]
budget = $((64 * batches)) samples
dataset = data/reacher2-random.hdf5 random env=reacher2
dataset = data/reacher2-expert.hdf5 expert env=reacher2
CFG
line() {  # label, run
  local sps bytes
  sps=$(tail -n +3 "$work/$2/progress.csv" | cut -d, -f9 | awk '{ s += $1; n++ } END { printf "%.1f", s / n }')
  bytes=$(grep -o '[0-9]* bytes per gradient collective' "$work/$2.log" | awk '{print $1}' || true)
  echo "$model, $1: samples/s $sps, $(awk -v s="$sps" 'BEGIN { printf "%.1f", 64000 / s }') ms per batch of 64," \
       "bytes per collective ${bytes:-0}, wall $3 s; load $(cut -d' ' -f1-3 /proc/loadavg)"
}
run() {  # label, name, launcher..., then odm's flags after --
  local label="$1" name="$2"; shift 2
  local launcher=()
  while [ "$1" != "--" ]; do launcher+=("$1"); shift; done; shift
  local t0; t0=$(date +%s.%N)
  "${launcher[@]}" "$odm" pretrain --config "$work/run.cfg" --out "$work/$name" "$@" > "$work/$name.log" 2>&1 ||
    { cat "$work/$name.log"; exit 1; }
  line "$label" "$name" "$(awk -v a="$t0" -v b="$(date +%s.%N)" 'BEGIN { printf "%.1f", b - a }')"
}
run "1 rank x 2 threads" r1t2 env -- --threads 2
run "1 rank x 1 thread" r1t1 env -- --threads 1
run "1 rank x 1 thread, 2 shards" r1s2 env -- --threads 1 --shards 2
run "2 ranks x 1 thread" r2 bash tests/dist/mpirun.sh 2 -- --threads 1
run "4 ranks x 1 thread (oversubscribed)" r4 bash tests/dist/mpirun.sh 4 -- --threads 1
python3 tests/dist/compare_checkpoints.py "$work/r2/checkpoint.safetensors" "$work/r1s2/checkpoint.safetensors" 0 |
  sed 's/^/2 ranks vs 1 rank, 2 shards: /'
