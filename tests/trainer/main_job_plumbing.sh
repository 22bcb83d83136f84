#!/usr/bin/env bash
# scripts/main.sh's plumbing at QUICK=tiny sizes (seconds, not a result): the whole pipeline runs
# and prints its table; a SIGTERM stops both lanes with status 130 and a rerun continues, skipping
# the phases that finished; a rerun of a finished job redoes nothing; bad settings are refused.
# Usage: main_job_plumbing.sh <path to odm> <scratch dir>
set -euo pipefail
odm="$1"
dir="$2"
main="$(cd "$(dirname "$0")/../.." && pwd)/scripts/main.sh"
rm -rf "$dir"
mkdir -p "$dir"
job() { ODM="$odm" QUICK=tiny OUT="$dir/run" bash "$main" "$@"; }

# Stopped once the first phase is done (lane B is then mid-way or done), then continued.
ODM="$odm" QUICK=tiny OUT="$dir/run" bash "$main" > "$dir/first.log" 2>&1 &
pid=$!  # the script's own process: the signal goes to it, as a user's kill would
for _ in $(seq 600); do [ -f "$dir/run/collect-hopper.done" ] && break; sleep 0.1; done
[ -f "$dir/run/collect-hopper.done" ] || { cat "$dir/first.log"; echo "collect-hopper never finished"; exit 1; }
kill -TERM "$pid"
rc=0; wait "$pid" || rc=$?
[ "$rc" -eq 130 ] || { cat "$dir/first.log"; echo "stopped job: status $rc, expected 130"; exit 1; }
[ ! -f "$dir/run/table.md" ] || { echo "the stopped job printed its table"; exit 1; }

job > "$dir/second.log" 2>&1 || { cat "$dir/second.log"; echo "the continued job failed"; exit 1; }
grep -q '^\[.*\] collect-hopper: done earlier' "$dir/second.log" || { cat "$dir/second.log"; echo "collect-hopper was not skipped"; exit 1; }
for run in "ODM (pretrained, then finetuned)" "ODM wo pretrain" "PPO-MLP" "(ODM pretrained, wo finetune)"; do
  grep -qF "| $run | " "$dir/run/table.md" || { cat "$dir/run/table.md"; echo "no row '$run'"; exit 1; }
done
# every row has a return (a number +- a number), the finetuned ones their step-0 evaluation too
[ "$(grep -cE '^\| [^|]+ \| -?[0-9.]+ \+- [0-9.]+ \(length [0-9.]+\) \|' "$dir/run/table.md")" -eq 4 ] ||
  { cat "$dir/run/table.md"; echo "a row lacks its return"; exit 1; }
[ "$(grep -cE '\(length [0-9.]+\) \| -?[0-9.]+ \+- [0-9.]+ \(length [0-9.]+\) \|' "$dir/run/table.md")" -eq 3 ] ||
  { cat "$dir/run/table.md"; echo "a trained row lacks its sampled-action return"; exit 1; }
[ "$(grep -cE '\| -?[0-9.]+ \+- [0-9.]+ \| [0-9]+ s \(CPU' "$dir/run/table.md")" -eq 2 ] ||
  { cat "$dir/run/table.md"; echo "the finetuned rows lack their step-0 evaluation or wall time"; exit 1; }

job > "$dir/third.log" 2>&1 || { cat "$dir/third.log"; echo "the rerun failed"; exit 1; }
[ "$(grep -c 'done earlier' "$dir/third.log")" -eq 7 ] || { cat "$dir/third.log"; echo "a finished phase ran again"; exit 1; }

# refusals
for bad in "SEED=x" "STEPS=0" "QUICK=huge"; do
  rc=0; env "$bad" ODM="$odm" OUT="$dir/never" bash "$main" > "$dir/bad.log" 2>&1 || rc=$?
  [ "$rc" -eq 2 ] && grep -q "main.sh: ${bad%%=*}" "$dir/bad.log" || { cat "$dir/bad.log"; echo "$bad: status $rc, expected 2 and a message"; exit 1; }
done
rc=0; bash "$main" --fast > "$dir/bad.log" 2>&1 || rc=$?
[ "$rc" -eq 2 ] && grep -q "unknown argument '--fast'" "$dir/bad.log" || { cat "$dir/bad.log"; echo "--fast: status $rc"; exit 1; }
echo "main job plumbing: ok"
