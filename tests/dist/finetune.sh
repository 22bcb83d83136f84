#!/usr/bin/env bash
# `mpirun -np 2 odm finetune` end to end (docs/design/0064), on the pure C++ reacher in seconds:
#   1. from scratch (running normalisers, the pretraining loss on) and from a tiny pretraining
#      checkpoint (its data's frozen statistics), the final checkpoint equals one process with the
#      same 2 shards to float32 rounding, and episodes.csv lists the same episodes;
#   2. stopped (a simulated Ctrl-C) and resumed under mpirun -np 2, the run ends bit-equal to the
#      uninterrupted 2-rank run (checkpoint, progress and evaluation rows);
#   3. resuming it on one process is refused, naming the rank counts; --envs that do not split
#      over the ranks are refused by name.
# Usage: tests/dist/finetune.sh <odm> <pretrain_fixture_datasets> <work folder>
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
odm="$1"; make="$2"; work="$3"
rm -rf "$work"; mkdir -p "$work/data"
"$make" "$work/data" 12 > /dev/null
mpi=(bash "$here/mpirun.sh" 2 "$odm")
common=(--body reacher2 --model tiny --envs 4 --steps-per-env 64 --minibatch 64 --epochs 2 --steps 1024
        --eval-episodes 4 --checkpoint-every 512 --threads 1)

"$odm" finetune "${common[@]}" --shards 2 --out "$work/one" > "$work/one.log" 2>&1 || { cat "$work/one.log"; exit 1; }
"${mpi[@]}" finetune "${common[@]}" --out "$work/two" > "$work/two.log" 2>&1 || { cat "$work/two.log"; exit 1; }
grep -q "data parallel: 2 ranks x 2 copies, 2 shards" "$work/two.log" || { cat "$work/two.log"; exit 1; }
python3 "$here/compare_checkpoints.py" "$work/one/checkpoint.safetensors" "$work/two/checkpoint.safetensors" 1e-5
# iteration, timesteps, copy and length of every episode (returns differ by rounding)
cmp <(cut -d, -f1-3,5 "$work/one/episodes.csv") <(cut -d, -f1-3,5 "$work/two/episodes.csv")
echo "from scratch: 2 ranks = 1 process with 2 shards to float rounding; the same episodes"

cat > "$work/tiny.cfg" <<CFG
model = tiny
batch = 8
warmup = 5
validate_every = 100
checkpoint_every = 100
log_every = 10
[stage reacher2]
budget = 160 samples
dataset = data/reacher2-expert.hdf5 expert env=reacher2
CFG
"$odm" pretrain --config "$work/tiny.cfg" --out "$work/pre" --threads 1 > "$work/pre.log" 2>&1 || { cat "$work/pre.log"; exit 1; }
pre=(--from "$work/pre/checkpoint.safetensors")
"$odm" finetune "${common[@]}" "${pre[@]}" --shards 2 --out "$work/pone" > "$work/pone.log" 2>&1 || { cat "$work/pone.log"; exit 1; }
"${mpi[@]}" finetune "${common[@]}" "${pre[@]}" --out "$work/ptwo" > "$work/ptwo.log" 2>&1 || { cat "$work/ptwo.log"; exit 1; }
grep -q "observations normalised by the pretraining data's statistics (frozen)" "$work/ptwo.log" || { cat "$work/ptwo.log"; exit 1; }
python3 "$here/compare_checkpoints.py" "$work/pone/checkpoint.safetensors" "$work/ptwo/checkpoint.safetensors" 1e-5
echo "from a pretraining checkpoint: 2 ranks = 1 process with 2 shards to float rounding"

status=0
"${mpi[@]}" finetune "${common[@]}" --out "$work/cut" --debug-stop-after 2 > "$work/cut.log" 2>&1 || status=$?
[ "$status" -eq 130 ] || { echo "a stopped 2-rank run exits with 130, got $status"; cat "$work/cut.log"; exit 1; }
"${mpi[@]}" finetune --resume "$work/cut/checkpoint.safetensors" --out "$work/cut" > "$work/resumed.log" 2>&1 ||
  { cat "$work/resumed.log"; exit 1; }
grep -q "resumed .* at step 512: run state restored, continues exactly" "$work/resumed.log" || { cat "$work/resumed.log"; exit 1; }
cmp "$work/cut/checkpoint.safetensors" "$work/two/checkpoint.safetensors"
cmp <(cut -d, -f1,2,5- "$work/cut/progress.csv") <(cut -d, -f1,2,5- "$work/two/progress.csv")
cmp "$work/cut/evaluations.csv" "$work/two/evaluations.csv"
echo "stopped and resumed under mpirun -np 2: checkpoint, progress and evaluations bit-equal to the uninterrupted run"

set +e
msg="$("$odm" finetune --resume "$work/cut/checkpoint.safetensors" --out "$work/cut" 2>&1)"; rc=$?
set -e
[ "$rc" -eq 2 ] || { echo "resume on one process: exit $rc, want 2"; echo "$msg"; exit 1; }
grep -q "is a run of 2 rank(s), this job has 1; resume it with mpirun -np 2" <<<"$msg" || { echo "$msg"; exit 1; }
set +e
msg="$("${mpi[@]}" finetune --body reacher2 --model tiny --envs 3 --out "$work/odd" 2>&1)"; rc=$?
set -e
[ "$rc" -ne 0 ] || { echo "--envs 3 over 2 ranks ran"; exit 1; }
grep -q "envs 3 does not split over 2 ranks" <<<"$msg" || { echo "$msg"; exit 1; }
echo "dist finetune: ok"
