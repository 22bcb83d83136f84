#!/usr/bin/env bash
# Ctrl-C (or SIGTERM, SIGHUP: the fifth argument) during `odm train` saves a checkpoint and exits with 130; `--resume` continues from it,
# and the result is the uninterrupted run's bit for bit: the same final checkpoint file and the
# same progress.csv rows (wall-clock columns aside).
# Usage: interrupt_and_resume.sh <path to odm> <scratch dir> [body] [steps] [INT|TERM|HUP]
set -euo pipefail
set -m  # job control: the background run gets SIGINT as a user's would (bash ignores it otherwise)
odm="$1"
dir="$2"
body="${3:-reacher2}"
steps="${4:-163840}"  # 40 iterations of 2 x 2048: far more than the one the interrupt waits for
signal="${5:-INT}"
code=$((128 + $(kill -l "$signal")))
rm -rf "$dir" "$dir.full"
"$odm" train --body "$body" --steps "$steps" --envs 2 --out "$dir" > "$dir.log" 2>&1 &
pid=$!
for _ in $(seq 1 600); do  # wait for the first iteration (the CSV has a data row)
  [ -f "$dir/progress.csv" ] && [ "$(wc -l < "$dir/progress.csv")" -ge 2 ] && break
  sleep 0.05
done
kill -"$signal" "$pid"
status=0
wait "$pid" || status=$?
grep -v '^train ' "$dir.log"
[ "$status" -eq "$code" ] || { echo "expected exit status $code after SIG$signal, got $status (finished first? raise steps)"; exit 1; }
grep -q "^stopped by SIG$signal: interrupted at step" "$dir.log" || { echo "no 'stopped by SIG$signal' line"; exit 1; }
[ -f "$dir/checkpoint.safetensors" ] || { echo "no checkpoint after Ctrl-C"; exit 1; }
at=$(sed -n 's/^stopped by SIG[A-Z]*: interrupted at step \([0-9]*\).*/\1/p' "$dir.log")
[ -n "$at" ] || { echo "no 'interrupted at step' line"; exit 1; }
"$odm" train --body "$body" --resume "$dir/checkpoint.safetensors" --out "$dir" --envs 2 --steps "$steps" \
  | grep -v '^train ' | tee "$dir.log2"
grep -q "^resumed .* at step $at (run state restored: continues exactly)" "$dir.log2" || { echo "did not resume exactly at step $at"; exit 1; }
grep -q "^done at step $steps" "$dir.log2" || { echo "did not finish at step $steps"; exit 1; }
"$odm" train --body "$body" --out "$dir.full" --envs 2 --steps "$steps" > "$dir.full.log" 2>&1
cmp "$dir/checkpoint.safetensors" "$dir.full/checkpoint.safetensors" ||
  { echo "the resumed run's final checkpoint differs from the uninterrupted run's"; exit 1; }
# progress.csv without time/fps (3) and time/time_elapsed (4): the numbers of every iteration.
cut -d, -f1,2,5- "$dir/progress.csv" > "$dir.rows"
cut -d, -f1,2,5- "$dir.full/progress.csv" > "$dir.full.rows"
diff "$dir.rows" "$dir.full.rows" || { echo "progress.csv rows differ"; exit 1; }
echo "SIG$signal at step $at of $steps; final checkpoints identical ($(stat -c %s "$dir.full/checkpoint.safetensors") bytes), $(($(wc -l < "$dir.rows") - 1)) progress rows identical"
echo "interrupt and resume: ok"
