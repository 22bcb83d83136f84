#!/usr/bin/env bash
# A run resumed from a periodic checkpoint ends exactly where the uninterrupted run ends: the two
# final checkpoint files are byte for byte equal (parameters, Adam moments, normalisers, PPO and
# environment state). Resumed in the run's own folder, as after a crash, the rows written after
# that checkpoint are dropped and done again: progress.csv ends as the uninterrupted run's.
# Usage: resume_is_exact.sh <path to odm> <scratch dir> <body> <steps> <from>
set -euo pipefail
odm="$1" dir="$2" body="$3" steps="$4" from="$5"
rm -rf "$dir"
"$odm" train --body "$body" --steps "$steps" --envs 2 --checkpoint-every "$from" --keep-checkpoints 1 \
  --out "$dir/full" > "$dir.full.log" 2>&1 || { cat "$dir.full.log"; exit 1; }
"$odm" train --body "$body" --steps "$steps" --envs 2 --resume "$dir/full/checkpoint-$from.safetensors" \
  --out "$dir/resumed" | grep -v '^train '
cmp "$dir/full/checkpoint.safetensors" "$dir/resumed/checkpoint.safetensors" ||
  { echo "resumed at $from: the final checkpoint differs from the uninterrupted run's"; exit 1; }
cp -r "$dir/full" "$dir/crashed"  # as if the run died after its last row, long after $from
"$odm" train --body "$body" --steps "$steps" --envs 2 --resume "$dir/crashed/checkpoint-$from.safetensors" \
  --out "$dir/crashed" > "$dir.crashed.log" 2>&1 || { cat "$dir.crashed.log"; exit 1; }
cmp "$dir/full/checkpoint.safetensors" "$dir/crashed/checkpoint.safetensors" ||
  { echo "resumed in place at $from: the final checkpoint differs"; exit 1; }
diff <(cut -d, -f1,2,5- "$dir/full/progress.csv") <(cut -d, -f1,2,5- "$dir/crashed/progress.csv") ||
  { echo "resumed in place: progress.csv differs from the uninterrupted run's"; exit 1; }
head -n 1 "$dir/resumed/progress.csv" | grep -q '^time/iterations,' || { echo "no header in the resumed folder's progress.csv"; exit 1; }
cp -r "$dir/full" "$dir/badlog"  # a damaged log is named, not half-read
sed -i '3s/^[0-9]*/12abc/' "$dir/badlog/progress.csv"
status=0
"$odm" train --body "$body" --steps "$steps" --envs 2 --resume "$dir/badlog/checkpoint-$from.safetensors" \
  --out "$dir/badlog" > "$dir.badlog.log" 2>&1 || status=$?
[ "$status" -ne 0 ] || { echo "a damaged progress.csv was accepted"; exit 1; }
grep -q "progress.csv:3: '12abc' is not a number" "$dir.badlog.log" || { cat "$dir.badlog.log"; exit 1; }
echo "$body resumed at step $from of $steps: final checkpoint identical, progress.csv continued"
