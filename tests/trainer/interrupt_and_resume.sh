#!/usr/bin/env bash
# Ctrl-C during `odm train` saves a checkpoint and exits with 130; `--resume` continues from it to
# the requested step count. Usage: interrupt_and_resume.sh <path to odm> <scratch dir>
set -euo pipefail
odm="$1"
dir="$2"
rm -rf "$dir"
"$odm" train --steps 100000000 --envs 2 --out "$dir" > "$dir.log" 2>&1 &
pid=$!
for _ in $(seq 1 100); do  # wait for the first iteration (the CSV has a data row)
  [ -f "$dir/progress.csv" ] && [ "$(wc -l < "$dir/progress.csv")" -ge 2 ] && break
  sleep 0.1
done
kill -INT "$pid"
status=0
wait "$pid" || status=$?
cat "$dir.log"
[ "$status" -eq 130 ] || { echo "expected exit status 130 after Ctrl-C, got $status"; exit 1; }
[ -f "$dir/checkpoint.safetensors" ] || { echo "no checkpoint after Ctrl-C"; exit 1; }
grep -q "^interrupted at step" "$dir.log" || { echo "no 'interrupted at step' line"; exit 1; }
at=$(sed -n 's/^interrupted at step \([0-9]*\).*/\1/p' "$dir.log")
"$odm" train --resume "$dir/checkpoint.safetensors" --out "$dir" --envs 2 --steps $((at + 8192)) | tee "$dir.log2"
grep -q "^resumed .* at step $at" "$dir.log2" || { echo "did not resume at step $at"; exit 1; }
grep -q "^done at step $((at + 8192))" "$dir.log2" || { echo "did not finish at step $((at + 8192))"; exit 1; }
echo "interrupt and resume: ok"
