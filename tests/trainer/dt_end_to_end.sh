#!/usr/bin/env bash
# odm train --algo dt end to end on a small reacher dataset (tests/pretrain_fixture_datasets.cpp):
#   a tiny run writes its checkpoint, progress.csv, settings and plot; a run stopped by a
#   (simulated) Ctrl-C and resumed ends byte for byte where the uninterrupted run ends; a NaN
#   stops the run naming the tensor and keeps the last good checkpoint; odm eval --algo dt plays
#   it conditioned on a target return (text and JSON); bad input is refused by name: a dataset of
#   another body, a NaN target return, --stochastic, settings changed on --resume.
# Usage: dt_end_to_end.sh <odm> <pretrain_fixture_datasets>
set -euo pipefail
odm="$1" make="$2"
dir="$(mktemp -d)"
trap 'rm -rf "$dir"' EXIT
mkdir -p "$dir/data"
"$make" "$dir/data" 12 > /dev/null
data="$dir/data/reacher2-expert.hdf5"
tiny=(--dataset "$data" --body reacher2 --steps 40 --batch 8 --context 5 --width 16 --layers 1 --warmup 10
      --log-every 5 --checkpoint-every 10 --max-timestep 50 --return-scale 0.1)
fail() { echo "$1"; [ -f "$2" ] && cat "$2"; exit 1; }

"$odm" train --algo dt "${tiny[@]}" --out "$dir/full" > "$dir/full.log" 2>&1 || fail "the run failed" "$dir/full.log"
for f in checkpoint.safetensors progress.csv settings.txt training.svg; do
  [ -s "$dir/full/$f" ] || fail "missing $f" "$dir/full.log"
done
head -1 "$dir/full/progress.csv" | grep -q '^step,lr,action_mse,grad_norm,samples_per_second$' || fail "progress.csv header" "$dir/full/progress.csv"
[ "$(wc -l < "$dir/full/progress.csv")" -eq 9 ] || fail "expected 8 rows of 5 updates" "$dir/full/progress.csv"
grep -q "done: 40 updates" "$dir/full.log" || fail "no done line" "$dir/full.log"

# Ctrl-C after update 13 (the row ends at 15, saves, stops) and --resume: the same final bytes.
status=0
"$odm" train --algo dt "${tiny[@]}" --out "$dir/cut" --debug-stop-after 13 > "$dir/cut.log" 2>&1 || status=$?
[ "$status" -eq 130 ] || fail "a stopped run exits with 130, got $status" "$dir/cut.log"
grep -q "stopped by SIGINT at update 15" "$dir/cut.log" || fail "no stop line" "$dir/cut.log"
"$odm" train --algo dt --resume "$dir/cut/checkpoint.safetensors" --out "$dir/cut" > "$dir/resumed.log" 2>&1 ||
  fail "the resume failed" "$dir/resumed.log"
grep -q "resumed .* at step 15: continues exactly" "$dir/resumed.log" || fail "no resume line" "$dir/resumed.log"
cmp "$dir/full/checkpoint.safetensors" "$dir/cut/checkpoint.safetensors" ||
  fail "the resumed run's final checkpoint differs from the uninterrupted run's" /dev/null
diff <(cut -d, -f1-4 "$dir/full/progress.csv") <(cut -d, -f1-4 "$dir/cut/progress.csv") ||
  fail "progress.csv (all but samples/s) differs after the resume" /dev/null

# A NaN in a parameter after update 12: named, the checkpoint of update 10 kept.
status=0
"$odm" train --algo dt "${tiny[@]}" --out "$dir/nan" --debug-inject-nan 12 > "$dir/nan.log" 2>&1 || status=$?
[ "$status" -eq 1 ] || fail "a NaN run exits with 1, got $status" "$dir/nan.log"
grep -q "update 1[2-9]: the loss is nan; parameter 'embed_timestep.weight' holds nan at entry 0" "$dir/nan.log" ||
  fail "NaN not named" "$dir/nan.log"
grep -q "the last good checkpoint is $dir/nan/checkpoint.safetensors" "$dir/nan.log" || fail "no last good checkpoint" "$dir/nan.log"

# odm eval --algo dt: a sentence and JSON, conditioned on the given target.
"$odm" eval --algo dt --checkpoint "$dir/full/checkpoint.safetensors" --episodes 4 --target-return -5 > "$dir/eval.log" 2>&1 ||
  fail "eval failed" "$dir/eval.log"
grep -q "^dt on reacher2, 4 episodes (deterministic conditioned on return -5.000000): return" "$dir/eval.log" ||
  fail "eval line" "$dir/eval.log"
"$odm" eval --algo dt --checkpoint "$dir/full/checkpoint.safetensors" --episodes 2 --json |
  grep -q '"algo": "dt", "body": "reacher2", .*"target_return": -[0-9.]*, "mean_return"' || fail "eval --json" /dev/null

expect_error() {  # expect_error <text> <args...>
  local text="$1"; shift
  local s=0
  "$odm" "$@" > "$dir/err.log" 2>&1 || s=$?
  [ "$s" -eq 2 ] || fail "expected status 2 for $*, got $s" "$dir/err.log"
  grep -qF -- "$text" "$dir/err.log" || fail "expected '$text' for $*" "$dir/err.log"
}
ck="$dir/full/checkpoint.safetensors"
expect_error "--body reacher3: the data is of body 'planar_reacher2' (n_s 11, n_a 2); body 'planar_reacher3' (n_s 14, n_a 3) is another body" \
  eval --algo dt --checkpoint "$ck" --body reacher3 --episodes 1
expect_error "--body reacher3: the data is of body 'planar_reacher2'" train --algo dt --dataset "$data" --body reacher3 --out "$dir/x"
expect_error "--target-return: 'nan' is not a finite number" eval --algo dt --checkpoint "$ck" --target-return nan
expect_error "--stochastic: the Decision Transformer's policy is deterministic" eval --algo dt --checkpoint "$ck" --stochastic
expect_error "--target-return: only --algo dt is conditioned on a return" eval --algo random --body reacher2 --target-return 3
expect_error "--width: --resume continues the run with its own settings" train --algo dt --resume "$ck" --width 8
expect_error "--dataset: give the dataset file DT trains on" train --algo dt
expect_error "--checkpoint: needed to play a DT policy" eval --algo dt --body reacher2
[ ! -e "$dir/x" ] || fail "a refused run left a directory" /dev/null
echo "odm train --algo dt: ran; resume byte-identical; NaN stopped and named; eval conditioned on a return; bad input refused"
