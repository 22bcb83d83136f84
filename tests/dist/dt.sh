#!/usr/bin/env bash
# `mpirun -np 2 odm train --algo dt` end to end (docs/design/0064), on the reacher fixture data:
#   1. two ranks (one shard each) end with the same tensors, bit for bit, and the same progress
#      rows as one process with the same 2 shards (gradients add shard by shard, then in rank
#      order: offline::DtTrainer);
#   2. stopped (a simulated Ctrl-C) and resumed under mpirun -np 2, the run ends byte-equal to the
#      uninterrupted 2-rank run; resuming it on one process is refused, naming the rank counts;
#   3. a NaN on the ranks ends the whole job (no rank left waiting in a collective), named.
# Usage: tests/dist/dt.sh <odm> <pretrain_fixture_datasets> <work folder>
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
odm="$1"; make="$2"; work="$3"
rm -rf "$work"; mkdir -p "$work/data"
"$make" "$work/data" 12 > /dev/null
tiny=(--algo dt --dataset "$work/data/reacher2-expert.hdf5" --body reacher2 --steps 40 --batch 8 --context 5
      --width 16 --layers 1 --warmup 10 --log-every 5 --checkpoint-every 10 --max-timestep 50 --return-scale 0.1
      --threads 1)
mpi=(bash "$here/mpirun.sh" 2 "$odm")

"$odm" train "${tiny[@]}" --shards 2 --out "$work/one" > "$work/one.log" 2>&1 || { cat "$work/one.log"; exit 1; }
"${mpi[@]}" train "${tiny[@]}" --out "$work/two" > "$work/two.log" 2>&1 || { cat "$work/two.log"; exit 1; }
grep -q "data parallel: 2 shards of 4 windows, 2 rank(s) x 1 shards" "$work/two.log" || { cat "$work/two.log"; exit 1; }
python3 "$here/compare_checkpoints.py" "$work/one/checkpoint.safetensors" "$work/two/checkpoint.safetensors" 0
# progress.csv without samples_per_second (column 5)
cmp <(cut -d, -f1-4 "$work/one/progress.csv") <(cut -d, -f1-4 "$work/two/progress.csv")
"$odm" train "${tiny[@]}" --out "$work/plain" > "$work/plain.log" 2>&1 || { cat "$work/plain.log"; exit 1; }
if python3 "$here/compare_checkpoints.py" "$work/plain/checkpoint.safetensors" "$work/two/checkpoint.safetensors" 0 \
  > /dev/null; then echo "one shard gave the 2-shard run's tensors: the check cannot fail"; exit 1; fi
echo "2 ranks = 1 process with 2 shards: tensors and progress rows bit-equal (1 shard differs)"

status=0
"${mpi[@]}" train "${tiny[@]}" --out "$work/cut" --debug-stop-after 13 > "$work/cut.log" 2>&1 || status=$?
[ "$status" -eq 130 ] || { echo "a stopped 2-rank run exits with 130, got $status"; cat "$work/cut.log"; exit 1; }
"${mpi[@]}" train --algo dt --resume "$work/cut/checkpoint.safetensors" --out "$work/cut" --threads 1 \
  > "$work/resumed.log" 2>&1 || { cat "$work/resumed.log"; exit 1; }
grep -q "resumed .* at step 15: continues exactly" "$work/resumed.log" || { cat "$work/resumed.log"; exit 1; }
cmp "$work/cut/checkpoint.safetensors" "$work/two/checkpoint.safetensors"
cmp <(cut -d, -f1-4 "$work/cut/progress.csv") <(cut -d, -f1-4 "$work/two/progress.csv")
echo "stopped and resumed under mpirun -np 2: the checkpoint is byte-equal to the uninterrupted run's"

set +e
msg="$("$odm" train --algo dt --resume "$work/cut/checkpoint.safetensors" --out "$work/cut" 2>&1)"; rc=$?
set -e
[ "$rc" -eq 2 ] || { echo "resume on one process: exit $rc, want 2"; echo "$msg"; exit 1; }
grep -q "is a run of 2 rank(s), this job has 1; resume it with mpirun -np 2" <<<"$msg" || { echo "$msg"; exit 1; }

set +e
timeout 120 "${mpi[@]}" train "${tiny[@]}" --out "$work/nan" --debug-inject-nan 7 > "$work/nan.log" 2>&1; rc=$?
set -e
[ "$rc" -ne 0 ] && [ "$rc" -ne 124 ] || { echo "a NaN under mpirun: exit $rc (124: the job hung)"; cat "$work/nan.log"; exit 1; }
grep -q "the loss is nan" "$work/nan.log" || { cat "$work/nan.log"; exit 1; }
echo "a NaN ends the 2-rank job, named (exit $rc)"
echo "dist dt: ok"
