#!/usr/bin/env bash
# A NaN in the parameters stops `odm train` with a message naming the parameter and the iteration,
# exit status 1, and the last good checkpoint kept: it loads and evaluates to finite numbers.
# Usage: nan_fault.sh <path to odm> <scratch dir>
set -euo pipefail
odm="$1" dir="$2"
rm -rf "$dir"
status=0
"$odm" train --steps 65536 --envs 2 --checkpoint-every 8192 --debug-inject-nan 3 --out "$dir" \
  > "$dir.log" 2>&1 || status=$?
grep -v '^train ' "$dir.log"
[ "$status" -eq 1 ] || { echo "expected exit status 1, got $status"; exit 1; }
grep -q "iteration 4 at the start of the iteration: parameter '.*' holds a NaN or infinity" "$dir.log" ||
  { echo "no message naming the parameter and iteration"; exit 1; }
grep -q "the last good checkpoint is $dir/checkpoint.safetensors" "$dir.log" || { echo "no last good checkpoint named"; exit 1; }
"$odm" eval --checkpoint "$dir/checkpoint.safetensors" --episodes 4 | tee "$dir.eval.log"
grep -Eq "return -[0-9]+\.[0-9]+ \+- [0-9]+\.[0-9]+" "$dir.eval.log" || { echo "the kept checkpoint does not evaluate"; exit 1; }
echo "nan fault: ok"
