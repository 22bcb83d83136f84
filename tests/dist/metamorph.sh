#!/usr/bin/env bash
# `mpirun -np 2 odm train --algo metamorph` end to end (docs/design/0064), a tiny model in seconds:
#   1. the final checkpoint equals one process with the same 2 shards to float32 rounding, and
#      episodes.csv lists the same episodes (iteration, step, global copy, body, length) in the
#      same order: rank 0 gathers every rank's;
#   2. resumed under mpirun -np 2 from a periodic checkpoint, the run ends bit-equal to the
#      uninterrupted 2-rank run; resuming it on one process is refused, naming the rank counts.
# Usage: tests/dist/metamorph.sh <odm> <work folder>
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
odm="$1"; work="$2"
rm -rf "$work"; mkdir -p "$work"
mpi=(bash "$here/mpirun.sh" 2 "$odm")
flags=(--algo metamorph --body reacher3 --metamorph-model 8,1,16,8 --steps-per-env 64 --minibatch 128
       --epochs 2 --envs 4 --steps 1024 --checkpoint-every 512 --threads 1)

"$odm" train "${flags[@]}" --shards 2 --out "$work/one" > "$work/one.log" 2>&1 || { cat "$work/one.log"; exit 1; }
"${mpi[@]}" train "${flags[@]}" --keep-checkpoints 1 --out "$work/two" > "$work/two.log" 2>&1 || { cat "$work/two.log"; exit 1; }
grep -q "data parallel: 2 ranks x 2 copies, 2 shards" "$work/two.log" || { cat "$work/two.log"; exit 1; }
python3 "$here/compare_checkpoints.py" "$work/one/checkpoint.safetensors" "$work/two/checkpoint.safetensors" 1e-5
cmp <(cut -d, -f1-4,6 "$work/one/episodes.csv") <(cut -d, -f1-4,6 "$work/two/episodes.csv")
[ "$(wc -l < "$work/two/episodes.csv")" -gt 10 ] || { echo "too few episodes to compare"; exit 1; }
echo "2 ranks = 1 process with 2 shards to float rounding; episodes.csv lists the same episodes"

"${mpi[@]}" train --resume "$work/two/checkpoint-512.safetensors" --steps 1024 --threads 1 --out "$work/resumed" \
  > "$work/resumed.log" 2>&1 || { cat "$work/resumed.log"; exit 1; }
grep -q "continues exactly" "$work/resumed.log" || { cat "$work/resumed.log"; exit 1; }
cmp "$work/resumed/checkpoint.safetensors" "$work/two/checkpoint.safetensors"
echo "resumed under mpirun -np 2 at step 512: the final checkpoint is byte-equal to the uninterrupted run's"

set +e
msg="$("$odm" train --resume "$work/two/checkpoint-512.safetensors" --out "$work/again" 2>&1)"; rc=$?
set -e
[ "$rc" -eq 2 ] || { echo "resume on one process: exit $rc, want 2"; echo "$msg"; exit 1; }
grep -q "is a run of 2 rank(s), this job has 1; resume it with mpirun -np 2" <<<"$msg" || { echo "$msg"; exit 1; }
echo "dist metamorph: ok"
