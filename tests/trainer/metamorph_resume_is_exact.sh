#!/usr/bin/env bash
# odm train --algo metamorph (one reacher; the many-bodies snapshot is tested in rl_metamorph_test):
# a run resumed from a periodic checkpoint ends exactly where the uninterrupted run ends (final checkpoint byte for byte: parameters, Adam, normalisers, PPO and
# every copy's body and environment).
# Then odm eval plays the checkpoint. Usage: metamorph_resume_is_exact.sh <path to odm> <scratch dir>
set -euo pipefail
odm="$1" dir="$2"
rm -rf "$dir"
flags=(--algo metamorph --body reacher3 --metamorph-model 8,1,16,8 --steps-per-env 64 --minibatch 128
       --epochs 2 --envs 4 --steps 1024 --checkpoint-every 512)
"$odm" train "${flags[@]}" --keep-checkpoints 1 --out "$dir/full" > "$dir.full.log" 2>&1 || { cat "$dir.full.log"; exit 1; }
"$odm" train --resume "$dir/full/checkpoint-512.safetensors" --steps 1024 --out "$dir/resumed" > "$dir.resumed.log" 2>&1 ||
  { cat "$dir.resumed.log"; exit 1; }
grep -q "continues exactly" "$dir.resumed.log" || { cat "$dir.resumed.log"; exit 1; }
cmp "$dir/full/checkpoint.safetensors" "$dir/resumed/checkpoint.safetensors" ||
  { echo "resumed at 512: the final checkpoint differs from the uninterrupted run's"; exit 1; }
"$odm" eval --checkpoint "$dir/full/checkpoint.safetensors" --episodes 4 | grep -q "metamorph on reacher3, 4 episodes" ||
  { echo "odm eval did not play the MetaMorph checkpoint"; exit 1; }
echo "metamorph resumed at step 512 of 1024: final checkpoint identical; odm eval plays it"
