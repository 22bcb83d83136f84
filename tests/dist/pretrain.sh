#!/usr/bin/env bash
# `mpirun -np 2 odm pretrain` end to end (docs/design/0048):
#   1. two ranks (one shard each) end with the same tensors, bit for bit, and the same progress and
#      validation rows as one process with the same 2 shards (gradients and validation sums add in
#      shard order on both);
#   2. stopped (a simulated Ctrl-C) and resumed under mpirun -np 2, the run ends byte-equal to the
#      uninterrupted 2-rank run; resuming it on one process is refused, naming the rank counts;
#   3. a NaN on the ranks ends the whole job (no rank left waiting in a collective), named.
# Usage: tests/dist/pretrain.sh <odm> <pretrain_fixture_datasets> <work folder>
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
odm="$1"; make="$2"; work="$3"
rm -rf "$work"; mkdir -p "$work/data"
"$make" "$work/data" 12 > /dev/null
cat > "$work/tiny.cfg" <<CFG
batch = 8
warmup = 5
validate_every = 10
checkpoint_every = 10
log_every = 5
rotate_every = 4
[stage reacher2]
budget = 240 samples
dataset = data/reacher2-random.hdf5 random env=reacher2
dataset = data/reacher2-expert.hdf5 expert env=reacher2
CFG
mpi=(bash "$here/mpirun.sh" 2 "$odm")

"$odm" pretrain --config "$work/tiny.cfg" --out "$work/one" --threads 1 --shards 2 > "$work/one.log" 2>&1 ||
  { cat "$work/one.log"; exit 1; }
"${mpi[@]}" pretrain --config "$work/tiny.cfg" --out "$work/two" --threads 1 > "$work/two.log" 2>&1 ||
  { cat "$work/two.log"; exit 1; }
grep -q "data parallel: 2 shards of 4 windows, 2 rank(s) x 1 shards" "$work/two.log" || { cat "$work/two.log"; exit 1; }
python3 "$here/compare_checkpoints.py" "$work/one/checkpoint.safetensors" "$work/two/checkpoint.safetensors" 0
# progress.csv without samples_per_second (column 9): every row's numbers.
cmp <(cut -d, -f1-8,10- "$work/one/progress.csv") <(cut -d, -f1-8,10- "$work/two/progress.csv")
cmp "$work/one/validation.csv" "$work/two/validation.csv"
echo "2 ranks = 1 process with 2 shards: tensors, progress and validation rows bit-equal"

status=0
"${mpi[@]}" pretrain --config "$work/tiny.cfg" --out "$work/cut" --threads 1 --debug-stop-after 13 > "$work/cut.log" 2>&1 ||
  status=$?
[ "$status" -eq 130 ] || { echo "a stopped 2-rank run exits with 130, got $status"; cat "$work/cut.log"; exit 1; }
"${mpi[@]}" pretrain --resume "$work/cut/checkpoint.safetensors" --out "$work/cut" --threads 1 > "$work/resumed.log" 2>&1 ||
  { cat "$work/resumed.log"; exit 1; }
grep -q "resumed .* at batch 15: continues exactly" "$work/resumed.log" || { cat "$work/resumed.log"; exit 1; }
cmp "$work/cut/checkpoint.safetensors" "$work/two/checkpoint.safetensors"
cmp <(cut -d, -f1-8,10- "$work/cut/progress.csv") <(cut -d, -f1-8,10- "$work/two/progress.csv")
echo "stopped and resumed under mpirun -np 2: the checkpoint is byte-equal to the uninterrupted run's"

set +e
msg="$("$odm" pretrain --resume "$work/cut/checkpoint.safetensors" --out "$work/cut" 2>&1)"; rc=$?
set -e
[ "$rc" -eq 2 ] || { echo "resume on one process: exit $rc, want 2"; exit 1; }
grep -q "is a run of 2 rank(s), this job has 1; resume it with mpirun -np 2" <<<"$msg" || { echo "$msg"; exit 1; }

set +e
timeout 120 "${mpi[@]}" pretrain --config "$work/tiny.cfg" --out "$work/nan" --threads 1 --debug-inject-nan 7 \
  > "$work/nan.log" 2>&1; rc=$?
set -e
[ "$rc" -ne 0 ] && [ "$rc" -ne 124 ] || { echo "a NaN under mpirun: exit $rc (124: the job hung)"; cat "$work/nan.log"; exit 1; }
grep -q "the loss is nan" "$work/nan.log" || { cat "$work/nan.log"; exit 1; }
echo "a NaN ends the 2-rank job, named (exit $rc)"
echo "dist pretrain: ok"
