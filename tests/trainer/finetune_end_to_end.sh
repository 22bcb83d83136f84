#!/usr/bin/env bash
# odm finetune end to end on the pure C++ reacher, in seconds:
#   a tiny model pretrained here (odm pretrain on tests/pretrain_fixture_datasets.cpp's reacher
#   data) is finetuned with PPO; after the same budget it beats the same model finetuned from
#   scratch (wo pretrain) and the Random baseline, by deterministic evaluation; odm eval plays
#   the finetuned checkpoint with the same numbers; a new body (reacher3) gets fresh modules on the
#   pretrained backbone; a run stopped by a (simulated) Ctrl-C and resumed ends byte for byte where
#   the uninterrupted run ends; a NaN stops the run keeping the last good checkpoint; bad input
#   (another kind of checkpoint, a missing file, a body wider than its family's padding, NaN) is
#   refused by name.
# Usage: finetune_end_to_end.sh <odm> <pretrain_fixture_datasets>
set -euo pipefail
odm="$1" make="$2"
dir="$(mktemp -d)"
trap 'rm -rf "$dir"' EXIT
mkdir -p "$dir/data"
"$make" "$dir/data" 40 > /dev/null
cat > "$dir/tiny.cfg" <<CFG
model = tiny
batch = 16
warmup = 10
lr = 1e-3
validate_every = 100
checkpoint_every = 1000
log_every = 20
[stage reacher2]
budget = 16000 samples
dataset = data/reacher2-reaching.hdf5 expert env=reacher2
CFG
"$odm" pretrain --config "$dir/tiny.cfg" --out "$dir/pre" > "$dir/pre.log" 2>&1 || { cat "$dir/pre.log"; exit 1; }
pre="$dir/pre/checkpoint.safetensors"

# The same budget for both: 8 iterations of 4 copies x 128 steps (PPO alone does not improve the
# reacher in so few steps: what the test shows is that the pretrained start survives finetuning).
common=(--body reacher2 --model tiny --steps 4096 --envs 4 --steps-per-env 128 --minibatch 128 --epochs 4
        --lr 1e-4 --log-std-init -2 --eval-episodes 50 --checkpoint-every 2048)
"$odm" finetune "${common[@]}" --from "$pre" --out "$dir/ft" > "$dir/ft.log" 2>&1 || { cat "$dir/ft.log"; exit 1; }
"$odm" finetune "${common[@]}" --out "$dir/scratch" > "$dir/scratch.log" 2>&1 || { cat "$dir/scratch.log"; exit 1; }
grep -q "preset 'tuned (pretrained)'" "$dir/ft.log" || { cat "$dir/ft.log"; exit 1; }
grep -q "start: from .*tensors pretrained, [0-9]* fresh (body 'reacher2' keeps its modules 'reacher2'; the value head)" "$dir/ft.log" ||
  { cat "$dir/ft.log"; exit 1; }
grep -q "preset 'tuned (wo pretrain)'" "$dir/scratch.log" || { cat "$dir/scratch.log"; exit 1; }
for f in checkpoint.safetensors progress.csv episodes.csv evaluations.csv learning_curve.svg settings.txt; do
  [ -s "$dir/ft/$f" ] || { echo "missing $f"; exit 1; }
done
head -1 "$dir/ft/progress.csv" | grep -q 'train/pretrain_loss' || { echo "no train/pretrain_loss column"; exit 1; }
final() { sed -n 's/^evaluation at step 4096 (50 episodes, deterministic): return \(-*[0-9.]*\) .*/\1/p' "$1"; }
ft=$(final "$dir/ft.log") scratch=$(final "$dir/scratch.log")
[ -n "$ft" ] && [ -n "$scratch" ] || { echo "no final evaluation"; cat "$dir/ft.log" "$dir/scratch.log"; exit 1; }
random=$("$odm" eval --algo random --body reacher2 --episodes 50 --json | sed 's/.*"mean_return": \([-0-9.e]*\).*/\1/')
echo "reacher2 after 4096 steps, 50 deterministic episodes: pretrained+finetuned $ft, wo pretrain $scratch, random $random"
awk -v a="$ft" -v b="$scratch" -v r="$random" 'BEGIN { exit !(a > b && a > r) }' ||
  { echo "finetuning the pretrained model did not beat wo pretrain and Random"; exit 1; }
# odm eval plays the finetuned checkpoint (its own seeds: a number, not the run's).
"$odm" eval --checkpoint "$dir/ft/checkpoint.safetensors" --episodes 4 > "$dir/eval.log" 2>&1 || { cat "$dir/eval.log"; exit 1; }
grep -q "finetuned ODM (tuned (pretrained)) on reacher2, 4 episodes (deterministic): return -[0-9.]* +- [0-9.]*, length 50.0" "$dir/eval.log" ||
  { cat "$dir/eval.log"; exit 1; }

# A body the checkpoint has no modules for: fresh ones on the pretrained backbone; the backbone frozen.
"$odm" finetune --body reacher3 --from "$pre" --freeze backbone --steps 256 --envs 2 --steps-per-env 64 --minibatch 64 \
  --epochs 1 --eval-episodes 2 --out "$dir/new" > "$dir/new.log" 2>&1 || { cat "$dir/new.log"; exit 1; }
grep -q "start: from .*new body: its modules and the value head" "$dir/new.log" || { cat "$dir/new.log"; exit 1; }
grep -q "family 'reacher3' (K 3, .*trained (freeze backbone)" "$dir/new.log" || { cat "$dir/new.log"; exit 1; }

# Ctrl-C (simulated after iteration 3, the run saves and stops) and --resume: byte for byte the full run.
status=0
"$odm" finetune "${common[@]}" --from "$pre" --out "$dir/cut" --debug-stop-after 3 > "$dir/cut.log" 2>&1 || status=$?
[ "$status" -eq 130 ] || { echo "a stopped run exits with 130, got $status"; cat "$dir/cut.log"; exit 1; }
grep -q "stopped by SIGINT: interrupted at step 1536" "$dir/cut.log" || { cat "$dir/cut.log"; exit 1; }
"$odm" finetune --resume "$dir/cut/checkpoint.safetensors" --out "$dir/cut" > "$dir/resumed.log" 2>&1 ||
  { cat "$dir/resumed.log"; exit 1; }
grep -q "resumed .* at step 1536: run state restored, continues exactly" "$dir/resumed.log" || { cat "$dir/resumed.log"; exit 1; }
cmp "$dir/ft/checkpoint.safetensors" "$dir/cut/checkpoint.safetensors" ||
  { echo "the resumed run's final checkpoint differs from the uninterrupted run's"; exit 1; }
diff <(cut -d, -f1,2,5- "$dir/ft/progress.csv") <(cut -d, -f1,2,5- "$dir/cut/progress.csv") ||
  { echo "progress.csv (all but time) differs after the resume"; exit 1; }
cmp "$dir/ft/evaluations.csv" "$dir/cut/evaluations.csv" || { echo "evaluations.csv differs after the resume"; exit 1; }

# A NaN in a parameter after iteration 5 (after the checkpoint at step 2048): named, the last good checkpoint kept.
status=0
"$odm" finetune "${common[@]}" --from "$pre" --out "$dir/nan" --debug-inject-nan 5 > "$dir/nan.log" 2>&1 || status=$?
[ "$status" -eq 1 ] || { echo "a NaN run exits with 1, got $status"; cat "$dir/nan.log"; exit 1; }
grep -q "holds a NaN or infinity" "$dir/nan.log" || { cat "$dir/nan.log"; exit 1; }
grep -q "the last good checkpoint is $dir/nan/checkpoint.safetensors" "$dir/nan.log" || { cat "$dir/nan.log"; exit 1; }

# Bad input, refused by name before a run directory appears.
expect_error() {  # expect_error <text> <args...>
  local text="$1"; shift
  local s=0
  "$odm" finetune "$@" > "$dir/err.log" 2>&1 || s=$?
  [ "$s" -eq 2 ] || { echo "expected status 2 for $*, got $s"; cat "$dir/err.log"; exit 1; }
  grep -qF -- "$text" "$dir/err.log" || { echo "expected '$text' for $*"; cat "$dir/err.log"; exit 1; }
}
expect_error "is a checkpoint of odm.algo 'finetune', not of odm pretrain (continue a finetuning run with --resume)" \
  --body reacher2 --from "$dir/ft/checkpoint.safetensors" --out "$dir/e1"
expect_error "--from: no file" --body reacher2 --from "$dir/nowhere.safetensors" --out "$dir/e2"
sed 's/env=reacher2/env=reacher3/g' "$dir/tiny.cfg" | sed 's/budget = 16000/budget = 32/' > "$dir/narrow.cfg"
"$odm" pretrain --config "$dir/narrow.cfg" --out "$dir/narrow" > "$dir/narrow.log" 2>&1 || { cat "$dir/narrow.log"; exit 1; }
expect_error "its layout is K, n, m, x = 3," --body reacher3 --from "$dir/narrow/checkpoint.safetensors" --out "$dir/e3"
expect_error "(more joints than the model's padding)" --body reacher3 --from "$dir/narrow/checkpoint.safetensors" --out "$dir/e3"
expect_error "lr: 'nan' is not a number in [0, 1]" --body reacher2 --lr nan --out "$dir/e4"
expect_error "--freeze backbone: a model from scratch has no pretrained backbone" --body reacher2 --freeze backbone --out "$dir/e5"
expect_error "drop --preset, --from, --body and the settings" --resume "$dir/ft/checkpoint.safetensors" --lr 1e-4
for e in e1 e2 e3 e4 e5; do [ ! -e "$dir/$e" ] || { echo "a refused run left $e behind"; exit 1; }; done
echo "odm finetune: pretrained beats wo pretrain and Random; new body; resume byte-identical; NaN stopped; bad input refused"
