#!/usr/bin/env bash
# odm collect end to end at a tiny size, and its resume: a collection ended abruptly (as kill -9
# does: --debug-kill-at at numbered points in the pioneer's training, between its snapshot and its
# checkpoint, halfway through a level, between levels; then a real kill -9 and a real Ctrl-C at
# whatever moment they land) and continued with --resume ends with byte-identical files to an
# uninterrupted collection's: every level in both layouts, the snapshots' evaluations.
# `odm dataset info` is checked against the summary the collection printed.
# Usage: collect_and_resume.sh <path to odm> <scratch dir> [body] [long pioneer steps] [long level steps]
# (the last two smaller under the sanitizers, where a step costs many times more: docs/design/0047)
set -euo pipefail
set -m  # job control: the background run gets SIGINT as a user's would
odm="$1"
dir="$2"
body="${3:-reacher2}"
long_steps="${4:-65536}"
long_level="${5:-20000}"
rm -rf "$dir"
mkdir -p "$dir"
# 8 iterations of 2 x 256 steps, a snapshot every 1024 steps (each second iteration), 1500-step levels.
args=(--body "$body" --steps 4096 --steps-per-env 256 --envs 2 --level-steps 1500 --snapshot-every 1024
      --snapshot-episodes 4 --minari)
files="random.hdf5 medium.hdf5 medium-replay.hdf5 expert.hdf5 medium-expert.hdf5 snapshots.csv
       minari/random/data/main_data.hdf5 minari/medium/data/main_data.hdf5
       minari/medium-replay/data/main_data.hdf5 minari/expert/data/main_data.hdf5
       minari/medium-expert/data/main_data.hdf5"
# progress.csv's rows without their timings: which rows, and the values a resumed run makes again.
rows() {
  awk -F, 'NR == 1 { for (i = 1; i <= NF; i++)
                       if ($i ~ /^(time\/iterations|time\/total_timesteps|rollout\/ep_rew_mean|collect\/phase|collect\/phase_steps|collect\/phase_return_mean)$/) k[i] = 1 }
           { s = ""; for (i = 1; i <= NF; i++) if (i in k) s = s $i ","; print s }' "$1/progress.csv"
}
same() {  # same <collection a> <collection b> <what>
  for f in $files; do
    cmp "$1/$f" "$2/$f" || { echo "$3: $f differs from the uninterrupted collection's"; exit 1; }
  done
  diff <(rows "$1") <(rows "$2") > /dev/null ||
    { diff <(rows "$1") <(rows "$2") | head; echo "$3: progress.csv's rows differ from the uninterrupted collection's"; exit 1; }
}

"$odm" collect "${args[@]}" --out "$dir/full" > "$dir/full.log" 2>&1 || { cat "$dir/full.log"; exit 1; }
for level in random medium medium-replay expert medium-expert; do
  [ -f "$dir/full/$level.hdf5" ] || { echo "no $level.hdf5"; exit 1; }
done
grep -q '^| medium-replay | ' "$dir/full/summary.txt" || { echo "no summary table"; exit 1; }
# progress.csv: the 8 pioneer iterations (phase 0) keyed 1..8, then the snapshots' evaluation
# (phase 1) and the five levels (phases 2..6) keyed 9..14, each level with its rows and return.
rows "$dir/full" > "$dir/rows.txt"
cat "$dir/rows.txt"
[ "$(sed -n '2,$p' "$dir/rows.txt" | cut -d, -f1 | tr '\n' ' ')" = "1 2 3 4 5 6 7 8 9 10 11 12 13 14 " ] ||
  { echo "progress.csv: rows are not keyed 1..14"; exit 1; }
[ "$(sed -n '2,$p' "$dir/rows.txt" | cut -d, -f4 | tr '\n' ' ')" = "0 0 0 0 0 0 0 0 1 2 3 4 5 6 " ] ||
  { echo "progress.csv: phases are not 8 iterations, the evaluation and five levels"; exit 1; }
phase=2
for level in random medium medium-replay expert medium-expert; do
  n=$(grep "^| $level | " "$dir/full/summary.txt" | cut -d'|' -f3 | tr -d ' ')
  [ "$(awk -F, -v p=$phase 'NR > 1 && $4 == p { print $5 }' "$dir/rows.txt")" = "$n" ] ||
    { echo "progress.csv: the $level row does not say its $n steps"; exit 1; }
  phase=$((phase + 1))
done

# odm dataset info agrees with the summary: samples, episodes, return, length.
"$odm" dataset info "$dir/full/medium.hdf5" > "$dir/info.txt"
cat "$dir/info.txt"
row=$(grep '^| medium | ' "$dir/full/summary.txt")
samples=$(echo "$row" | cut -d'|' -f3 | tr -d ' ')
episodes=$(echo "$row" | cut -d'|' -f4 | tr -d ' ')
ret=$(echo "$row" | cut -d'|' -f5 | sed 's/^ *//; s/ *$//')
len=$(echo "$row" | cut -d'|' -f6 | sed 's/^ *//; s/ *$//')
grep -qx "samples: $samples" "$dir/info.txt" || { echo "info: samples differ from the summary's $samples"; exit 1; }
grep -qx "episodes: $episodes" "$dir/info.txt" || { echo "info: episodes differ from the summary's $episodes"; exit 1; }
grep -qx "return: $ret" "$dir/info.txt" || { echo "info: return differs from the summary's $ret"; exit 1; }
grep -qx "length: $len" "$dir/info.txt" || { echo "info: length differs from the summary's $len"; exit 1; }
grep -q "^body: [^ ]* (K [0-9]*, n [0-9]*, m [0-9]*, x [0-9]*; n_s [0-9]*, n_a [0-9]*) (from the file)" "$dir/info.txt" || { echo "info: no body line"; exit 1; }
grep -q "^pioneer: odm collect medium: PPO-MLP pioneer" "$dir/info.txt" || { echo "info: no pioneer line"; exit 1; }
[ "$samples" = 1500 ] || { echo "medium has $samples samples, asked for 1500"; exit 1; }
# The Minari copy holds the same data: the same digest and statistics.
"$odm" dataset info "$dir/full/minari/medium/data/main_data.hdf5" > "$dir/info_minari.txt"
diff <(grep -v '^file:\|^layout:' "$dir/info.txt") <(grep -v '^file:\|^layout:' "$dir/info_minari.txt") ||
  { echo "the Minari file's data differ from the D4RL file's"; exit 1; }

# A file in D4RL's own layout without odm's metadata (as h5py writes one; skipped without h5py)
# reads with the body given: the same data, digest included.
if /usr/bin/python3 -c 'import h5py' 2> /dev/null; then
  /usr/bin/python3 - "$dir/full/medium.hdf5" "$dir/plain.hdf5" <<'PY'
import sys, h5py
with h5py.File(sys.argv[1], "r") as src, h5py.File(sys.argv[2], "w") as dst:
    for key in ("observations", "actions", "rewards", "terminals", "timeouts", "next_observations"):
        dst[key] = src[key][()]
PY
  if "$odm" dataset info "$dir/plain.hdf5" > "$dir/plain.log" 2>&1; then echo "read a file without a body"; exit 1; fi
  grep -q "the file has no body" "$dir/plain.log" || { cat "$dir/plain.log"; exit 1; }
  "$odm" dataset info "$dir/plain.hdf5" --body "$body" > "$dir/info_plain.txt"
  grep -q "^pioneer: (not recorded)" "$dir/info_plain.txt" || { echo "plain file: pioneer line"; exit 1; }
  grep -q "(given)$" "$dir/info_plain.txt" || { echo "plain file: the body is not the given one"; exit 1; }
  diff <(grep '^samples\|^episodes\|^return\|^length\|^digest' "$dir/info.txt") \
       <(grep '^samples\|^episodes\|^return\|^length\|^digest' "$dir/info_plain.txt") ||
    { echo "the plain D4RL file reads differently"; exit 1; }
else
  echo "(h5py not importable: the plain D4RL-layout check is skipped)"
fi

# Ended abruptly at point k (see collect_command.cpp's kill_point), then resumed; for reacher2's 8
# iterations: 1-12 the pioneer (iterations, snapshots), then halfway/after each level.
for k in 1 2 6 12 13 14 17 19 20; do
  out="$dir/kill$k"
  status=0
  "$odm" collect "${args[@]}" --out "$out" --debug-kill-at "$k" > "$out.log" 2>&1 || status=$?
  [ "$status" -eq 137 ] || { cat "$out.log"; echo "kill point $k: expected status 137, got $status"; exit 1; }
  "$odm" collect "${args[@]}" --resume "$out" > "$out.resume.log" 2>&1 || { cat "$out.resume.log"; exit 1; }
  same "$out" "$dir/full" "killed at point $k and resumed"
done
# Killed twice, resumed twice.
out="$dir/twice"
"$odm" collect "${args[@]}" --out "$out" --debug-kill-at 5 > /dev/null 2>&1 || true
"$odm" collect "${args[@]}" --resume "$out" --debug-kill-at 9 > /dev/null 2>&1 || true
"$odm" collect "${args[@]}" --resume "$out" > "$out.log" 2>&1 || { cat "$out.log"; exit 1; }
same "$out" "$dir/full" "killed twice"

# A real kill -9 and a real Ctrl-C, at whatever moment they land, on a longer pioneer.
long=(--body "$body" --steps "$long_steps" --steps-per-env 256 --envs 2 --level-steps "$long_level"
      --snapshot-every 4096 --snapshot-episodes 4)
"$odm" collect "${long[@]}" --out "$dir/long" > "$dir/long.log" 2>&1
for sig in KILL INT; do
  out="$dir/sig$sig"
  "$odm" collect "${long[@]}" --out "$out" > "$out.log" 2>&1 &
  pid=$!
  for _ in $(seq 1 400); do  # until the pioneer has a few rollouts
    [ "$(ls "$out/pioneer" 2>/dev/null | grep -c '^rollout-')" -ge 4 ] && break
    sleep 0.02
  done
  kill -"$sig" "$pid"
  status=0
  wait "$pid" || status=$?
  echo "SIG$sig: status $status"
  [ "$status" -ne 0 ] || echo "(SIG$sig landed after the collection had finished)"
  if [ "$sig" = INT ] && [ "$status" -ne 0 ]; then
    [ "$status" -eq 130 ] || { cat "$out.log"; echo "Ctrl-C: expected status 130, got $status"; exit 1; }
    grep -q "continue with --resume" "$out.log" || { echo "Ctrl-C: no 'continue with --resume' line"; exit 1; }
  fi
  "$odm" collect "${long[@]}" --resume "$out" > "$out.resume.log" 2>&1 || { cat "$out.resume.log"; exit 1; }
  for f in random.hdf5 medium.hdf5 medium-replay.hdf5 expert.hdf5 medium-expert.hdf5 snapshots.csv; do
    cmp "$out/$f" "$dir/long/$f" || { echo "SIG$sig and resume: $f differs"; exit 1; }
  done
  diff <(rows "$out") <(rows "$dir/long") > /dev/null || { echo "SIG$sig and resume: progress.csv's rows differ"; exit 1; }
done

# Refusals: an existing collection without --resume or --overwrite; a resume with other sizes.
if "$odm" collect "${args[@]}" --out "$dir/full" > "$dir/refuse.log" 2>&1; then echo "reused a collection silently"; exit 1; fi
grep -q "already holds a collection; continue it with --resume" "$dir/refuse.log" || { cat "$dir/refuse.log"; exit 1; }
if "$odm" collect "${args[@]/1500/1600}" --resume "$dir/full" > "$dir/refuse2.log" 2>&1; then
  echo "resumed with other sizes"; exit 1
fi
grep -q "the collection was started with 'level_steps = 1500', this command says 'level_steps = 1600'" "$dir/refuse2.log" ||
  { cat "$dir/refuse2.log"; exit 1; }
"$odm" collect "${args[@]}" --out "$dir/full" --overwrite > "$dir/overwrite.log" 2>&1 || { cat "$dir/overwrite.log"; exit 1; }
same "$dir/full" "$dir/kill1" "overwritten"
echo "collect and resume: ok"
