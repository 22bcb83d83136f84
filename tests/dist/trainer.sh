#!/usr/bin/env bash
# `mpirun -np 2 odm train` end to end (docs/design/0064):
#   1. its final checkpoint equals, to float32 rounding, one process with the same 2 shards and
#      the same global batch (4 copies, minibatch 64, normalisation on);
#   2. stopped at half the budget and resumed under mpirun -np 2, it ends bit-equal to the
#      uninterrupted 2-rank run (checkpoint and progress rows, evaluations included);
#   3. resuming it on one process is refused, naming the rank counts;
#   4. SIGUSR1 to mpirun (which forwards it to every rank) stops the job at an iteration's end
#      with a checkpoint (exit 138); resumed, it ends bit-equal to an uninterrupted 2-rank run.
# Usage: tests/dist/trainer.sh <odm> <work folder>
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
odm="$1"; work="$2"
rm -rf "$work"; mkdir -p "$work"
common=(--body reacher2 --envs 4 --steps-per-env 128 --minibatch 64 --epochs 4 --threads 1
        --normalize-observations true --normalize-rewards true --eval-every 1024 --eval-episodes 4)
mpi=(bash "$here/mpirun.sh" 2 "$odm")

"$odm" train "${common[@]}" --steps 2048 --shards 2 --out "$work/one" > "$work/one.log"
"${mpi[@]}" train "${common[@]}" --steps 2048 --out "$work/two" > "$work/two.log"
grep -q "data parallel: 2 ranks x 2 copies, 2 shards" "$work/two.log"
# Float32 training: the two runs sum the same numbers in different orders (per rank, then over
# ranks); measured worst 8.9e-08 after 16 updates.
python3 "$here/compare_checkpoints.py" "$work/one/checkpoint.safetensors" "$work/two/checkpoint.safetensors" 1e-5

"${mpi[@]}" train "${common[@]}" --steps 1024 --out "$work/split" > "$work/split1.log"
"${mpi[@]}" train "${common[@]}" --steps 2048 --out "$work/split" --resume "$work/split/checkpoint.safetensors" > "$work/split2.log"
grep -q "run state restored: continues exactly" "$work/split2.log"
cmp "$work/split/checkpoint.safetensors" "$work/two/checkpoint.safetensors"
# progress.csv without time/fps (3) and time/time_elapsed (4): every iteration's numbers.
cmp <(cut -d, -f1,2,5- "$work/split/progress.csv") <(cut -d, -f1,2,5- "$work/two/progress.csv")
echo "resumed 2-rank run: checkpoint and progress rows bit-equal to the uninterrupted one"

set +e
msg="$("$odm" train "${common[@]}" --steps 4096 --out "$work/split" --resume "$work/split/checkpoint.safetensors" 2>&1)"
rc=$?
set -e
[ "$rc" -eq 2 ] || { echo "resume on one process: exit $rc, want 2"; exit 1; }
grep -q "is a run of 2 rank(s), this job has 1; resume it with mpirun -np 2" <<<"$msg" || { echo "$msg"; exit 1; }

"${mpi[@]}" train "${common[@]}" --steps 32768 --out "$work/usr1" > "$work/usr1.log" 2>&1 &
job=$!
for _ in $(seq 600); do  # until two iterations are logged (at most 60 s)
  [ "$(wc -l < "$work/usr1/progress.csv" 2>/dev/null || echo 0)" -ge 3 ] && break
  sleep 0.1
done
kill -USR1 "$job"
set +e; wait "$job"; rc=$?; set -e
[ "$rc" -eq 138 ] || { echo "SIGUSR1: exit $rc, want 138"; tail -5 "$work/usr1.log"; exit 1; }
grep -q "stopped by SIGUSR1" "$work/usr1.log"
"${mpi[@]}" train "${common[@]}" --steps 32768 --out "$work/usr1" --resume "$work/usr1/checkpoint.safetensors" > "$work/usr1b.log"
"${mpi[@]}" train "${common[@]}" --steps 32768 --out "$work/usr1full" > "$work/usr1full.log"
cmp "$work/usr1/checkpoint.safetensors" "$work/usr1full/checkpoint.safetensors"
echo "SIGUSR1 to mpirun: stopped with a checkpoint (exit 138), resumed bit-equal"
echo "dist trainer: ok"
