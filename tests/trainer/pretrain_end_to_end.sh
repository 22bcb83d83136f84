#!/usr/bin/env bash
# odm pretrain end to end on small reacher datasets (tests/pretrain_fixture_datasets.cpp):
#   a tiny two-stage curriculum runs and writes its checkpoint, logs, stage checkpoints and plot;
#   a run stopped by a (simulated) Ctrl-C and resumed ends byte for byte where the uninterrupted
#   run ends; a NaN stops the run naming the tensor and keeps the last good checkpoint; bad input
#   (a family's width mismatch, unknown settings, a missing dataset) is refused by name;
#   odm eval plays the pretrained checkpoint on its bodies.
# Usage: pretrain_end_to_end.sh <odm> <pretrain_fixture_datasets>
set -euo pipefail
odm="$1" make="$2"
dir="$(mktemp -d)"
trap 'rm -rf "$dir"' EXIT
mkdir -p "$dir/data"
"$make" "$dir/data" 12 > /dev/null
cat > "$dir/tiny.cfg" <<CFG
# two bodies, two pioneers each, listed against the paper's order and expert-last
batch = 8
warmup = 5
validate_every = 20
checkpoint_every = 20
log_every = 5
rotate_every = 4
[stage reacher3]
budget = 320 samples
dataset = data/reacher3-random.hdf5 random env=reacher3
dataset = data/reacher3-expert.hdf5 expert env=reacher3
[stage reacher2]
budget = 0.5 epochs
dataset = data/reacher2-random.hdf5 random env=reacher2
dataset = data/reacher2-expert.hdf5 expert env=reacher2
CFG
"$odm" pretrain --config "$dir/tiny.cfg" --out "$dir/full" > "$dir/full.log" 2>&1 || { cat "$dir/full.log"; exit 1; }
for f in checkpoint.safetensors progress.csv validation.csv pretraining.svg settings.cfg stage-0-reacher3.safetensors \
         stage-1-reacher2.safetensors; do
  [ -s "$dir/full/$f" ] || { echo "missing $f"; cat "$dir/full.log"; exit 1; }
done
grep -q "stage 0 reacher3: batches 0..39: reacher3-expert.hdf5 reacher3-random.hdf5" "$dir/full.log" ||
  { echo "stages not in the given order with expert first"; cat "$dir/full.log"; exit 1; }
head -1 "$dir/full/progress.csv" | grep -q '^batch,samples,stage,lr,loss,imitation_mse,prediction_mse,grad_norm,samples_per_second,val/reacher3/action_mse' ||
  { echo "progress.csv header"; head -2 "$dir/full/progress.csv"; exit 1; }
grep -q 'stroke-dasharray\|start of reacher2' "$dir/full/pretraining.svg" || { echo "no stage boundary in the plot"; exit 1; }

# The ablations run: mixed datasets, no prompt, no prediction, the public code's layout.
"$odm" pretrain --config "$dir/tiny.cfg" --out "$dir/ablations" --no-curriculum --no-prompt --no-prediction \
  --layout step_tokens --budget-scale 0.25 > "$dir/ablations.log" 2>&1 || { cat "$dir/ablations.log"; exit 1; }
grep -q "step_tokens layout, prompt off), 4 datasets, 1 stages (mixed: no curriculum)" "$dir/ablations.log" ||
  { cat "$dir/ablations.log"; exit 1; }
grep -q "^eta_p = 0$" "$dir/ablations/settings.cfg" || { echo "--no-prediction did not set eta_p = 0"; exit 1; }

# Ctrl-C (simulated after batch 23: the run finishes its row at 25, saves and stops) and --resume.
status=0
"$odm" pretrain --config "$dir/tiny.cfg" --out "$dir/cut" --debug-stop-after 23 > "$dir/cut.log" 2>&1 || status=$?
[ "$status" -eq 130 ] || { echo "a stopped run exits with 130, got $status"; cat "$dir/cut.log"; exit 1; }
grep -q "stopped by SIGINT at batch 25" "$dir/cut.log" || { cat "$dir/cut.log"; exit 1; }
"$odm" pretrain --resume "$dir/cut/checkpoint.safetensors" --out "$dir/cut" > "$dir/resumed.log" 2>&1 ||
  { cat "$dir/resumed.log"; exit 1; }
grep -q "resumed .* at batch 25: continues exactly" "$dir/resumed.log" || { cat "$dir/resumed.log"; exit 1; }
cmp "$dir/full/checkpoint.safetensors" "$dir/cut/checkpoint.safetensors" ||
  { echo "the resumed run's final checkpoint differs from the uninterrupted run's"; exit 1; }
diff <(cut -d, -f1-8,10- "$dir/full/progress.csv") <(cut -d, -f1-8,10- "$dir/cut/progress.csv") ||
  { echo "progress.csv (all but samples/s) differs after the resume"; exit 1; }
cmp "$dir/full/validation.csv" "$dir/cut/validation.csv" || { echo "validation.csv differs"; exit 1; }

# A NaN in a parameter after batch 12: named, the checkpoint of batch 0..10 kept (none yet at 20).
status=0
"$odm" pretrain --config "$dir/tiny.cfg" --out "$dir/nan" --debug-inject-nan 12 --checkpoint-every 10 \
  > "$dir/nan.log" 2>&1 || status=$?
[ "$status" -eq 1 ] || { echo "a NaN run exits with 1, got $status"; cat "$dir/nan.log"; exit 1; }
grep -q "batch 12 (stage 'reacher3', dataset 'reacher3-random.hdf5'): the loss is nan" "$dir/nan.log" ||
  { cat "$dir/nan.log"; exit 1; }
grep -q "parameter 'morphology_encoder.blocks.0.ln1.weight' holds nan at entry 0" "$dir/nan.log" || { cat "$dir/nan.log"; exit 1; }
grep -q "the last good checkpoint is $dir/nan/checkpoint.safetensors" "$dir/nan.log" || { cat "$dir/nan.log"; exit 1; }

# Bad input, refused by name before a run directory appears.
expect_error() {  # expect_error <text> <args...>
  local text="$1"; shift
  local s=0
  "$odm" pretrain "$@" > "$dir/err.log" 2>&1 || s=$?
  [ "$s" -eq 2 ] || { echo "expected status 2 for $*, got $s"; cat "$dir/err.log"; exit 1; }
  grep -qF -- "$text" "$dir/err.log" || { echo "expected '$text' for $*"; cat "$dir/err.log"; exit 1; }
}
sed 's/\[stage reacher2\]/[stage reacher3x]/; s/env=reacher2/env=reacher2/' "$dir/tiny.cfg" |
  sed 's/^\[stage reacher3x\]/[stage reacher3]/' > "$dir/mixed_widths.cfg"
printf 'batch = 8\n[stage reacher3]\nbudget = 16 samples\ndataset = data/reacher3-expert.hdf5 expert\ndataset = data/reacher2-expert.hdf5 expert\n' > "$dir/widths.cfg"
expect_error "body 'planar_reacher2' has K, n, m, x = 2," --config "$dir/widths.cfg" --out "$dir/e1"
printf 'batchsize = 8\n' > "$dir/unknown.cfg"
expect_error "unknown.cfg:1: unknown setting 'batchsize'" --config "$dir/unknown.cfg" --out "$dir/e2"
printf '[stage reacher2]\nbudget = 16 samples\ndataset = data/nope.hdf5 expert\n' > "$dir/missing.cfg"
expect_error "nope.hdf5" --config "$dir/missing.cfg" --out "$dir/e3"
printf 'lr = 2\n[stage reacher2]\nbudget = 16 samples\ndataset = data/reacher2-expert.hdf5 expert\n' > "$dir/lr.cfg"
expect_error "lr: '2' is not a number in (0, 1]" --config "$dir/lr.cfg" --out "$dir/e4"
expect_error "drop --config" --resume "$dir/full/checkpoint.safetensors" --config "$dir/tiny.cfg" --out "$dir/e5"
for e in e1 e2 e3 e4; do [ ! -e "$dir/$e" ] || { echo "a refused run left $e behind"; exit 1; }; done

# The pretrained model acting alone on its bodies.
"$odm" eval --checkpoint "$dir/full/checkpoint.safetensors" --episodes 4 > "$dir/eval.log" 2>&1 || { cat "$dir/eval.log"; exit 1; }
grep -q "pretrained (wo finetune) on reacher3, 4 episodes (deterministic): return" "$dir/eval.log" || { cat "$dir/eval.log"; exit 1; }
grep -q "pretrained (wo finetune) on reacher2, 4 episodes" "$dir/eval.log" || { cat "$dir/eval.log"; exit 1; }
"$odm" eval --checkpoint "$dir/full/checkpoint.safetensors" --body reacher2 --episodes 2 --json | grep -q '"algo": "pretrain", "body": "reacher2"' ||
  { echo "eval --json of one body"; exit 1; }
echo "odm pretrain: tiny curriculum ran; resume byte-identical; NaN stopped and named; bad input refused; eval played both bodies"
