#!/usr/bin/env bash
# The default pioneer set in one command: for each body, `odm collect` (a PPO pioneer and D4RL's
# five levels, docs/datasets.md), resumable, one log per body, wall times measured.
#
#   bash scripts/pioneers.sh                          # hopper halfcheetah walker2d ant + 100 Unimals
#   bash scripts/pioneers.sh --bodies hopper --unimal-count 0 --level-steps 200000
#   bash scripts/pioneers.sh --bodies "" --unimal-count 10        # ten Unimal pioneers only
#
# Rerun the same command after a kill or a reboot: finished bodies are skipped (their summary.txt
# exists), a body begun is continued with `odm collect --resume` (same flags, so the same files),
# the rest start. Datasets stay under --out (default runs/pioneers, gitignored): never commit them.
#
# Sizes: the D4RL bodies take D4RL's 1M steps per level (--level-steps) and the pioneer budget of
# their settings file (1M; --steps overrides it for all). A Unimal pioneer gets --unimal-steps of
# PPO (default 200000) and levels of 1638400 / count steps each, so each level of the Unimal set
# totals the paper's 1,638,400 samples (its table's unimal row); the count is the first N training
# bodies in name order. Other flags after `--` go to every odm collect.
# Times: <out>/times.csv gets one row per body run (seconds, what it did), <out>/summary.md the
# levels' statistics of every finished body and the total.
set -euo pipefail

root="$(cd "$(dirname "$0")/.." && pwd)"
odm="${ODM:-$root/build/release/examples/odm}"
out="runs/pioneers"
bodies="hopper halfcheetah walker2d ant"
unimal_count=100
unimal_steps=200000
level_steps=1000000
steps=""
extra=()
while [ $# -gt 0 ]; do
  case "$1" in
    --bodies) bodies="$2"; shift 2 ;;
    --unimal-count) unimal_count="$2"; shift 2 ;;
    --unimal-steps) unimal_steps="$2"; shift 2 ;;
    --level-steps) level_steps="$2"; shift 2 ;;
    --steps) steps="$2"; shift 2 ;;
    --out) out="$2"; shift 2 ;;
    --odm) odm="$2"; shift 2 ;;
    --) shift; extra=("$@"); break ;;
    -h|--help) sed -n '2,20p' "$0"; exit 0 ;;
    *) echo "pioneers.sh: unknown option '$1' (see --help)" >&2; exit 2 ;;
  esac
done
for v in "$unimal_count" "$unimal_steps" "$level_steps" ${steps:+"$steps"}; do
  [[ "$v" =~ ^[0-9]+$ ]] || { echo "pioneers.sh: '$v' is not a whole number" >&2; exit 2; }
done
[ -x "$odm" ] || { echo "pioneers.sh: no odm at $odm (build it: cmake --build build/release --target odm_trainer, or set ODM)" >&2; exit 2; }
mkdir -p "$out"
[ -f "$out/times.csv" ] || echo "body,seconds,what,finished_utc" > "$out/times.csv"

unimals=()
if [ "$unimal_count" -gt 0 ]; then
  udir=""
  for d in "${ODM_UNIMAL_DIR:-}" "$root/data/unimal-100" "$root/../shared/data/unimal-100"; do
    [ -n "$d" ] && [ -d "$d/xml" ] && { udir="$d"; break; }
  done
  [ -n "$udir" ] || { echo "pioneers.sh: no Unimal bodies found (bash scripts/fetch_unimal.sh, or set ODM_UNIMAL_DIR)" >&2; exit 2; }
  mapfile -t unimals < <(ls "$udir/xml"/*.xml | sort | head -n "$unimal_count")
  [ "${#unimals[@]}" -eq "$unimal_count" ] || { echo "pioneers.sh: only ${#unimals[@]} Unimal bodies in $udir/xml" >&2; exit 2; }
fi

start=$(date +%s)
run_one() {  # run_one <name> <odm collect args...>
  local name="$1"; shift
  local folder="$out/$name" log="$out/$name.log" what
  if [ -f "$folder/summary.txt" ]; then
    echo "$name: done earlier ($folder/summary.txt)"
    return 0
  fi
  if [ -f "$folder/collect.txt" ]; then what=resumed; set -- "$@" --resume "$folder"
  else what=started; set -- "$@" --out "$folder" --overwrite; fi
  echo "$name: $what $(date -u +%FT%TZ), log $log"
  local t0; t0=$(date +%s)
  "$odm" collect "$@" >> "$log" 2>&1 || { echo "$name: odm collect failed (status $?); see $log" >&2; return 1; }
  local t1; t1=$(date +%s)
  echo "$name,$((t1 - t0)),$what,$(date -u +%FT%TZ)" >> "$out/times.csv"
  echo "$name: $((t1 - t0)) s"
  tail -n 12 "$folder/summary.txt"
}

for b in $bodies; do
  # --threads 2: both cores for every pioneer (halfcheetah's file trains one copy: its kernels use them)
  run_one "$b" --body "$b" --level-steps "$level_steps" --threads 2 ${steps:+--steps "$steps"} "${extra[@]}"
done
if [ "${#unimals[@]}" -gt 0 ]; then
  per_body=$(( (1638400 + unimal_count - 1) / unimal_count ))
  for f in "${unimals[@]}"; do
    run_one "unimal-$(basename "$f" .xml)" --unimal "$f" --level-steps "$per_body" --steps "$unimal_steps" \
      --envs 2 --threads 2 --snapshot-every 10000 --normalize-observations --normalize-rewards "${extra[@]}"
  done
fi
total=$(( $(date +%s) - start ))

{
  echo "# pioneers: $(date -u +%FT%TZ), this invocation ${total} s"
  echo
  for s in "$out"/*/summary.txt; do [ -f "$s" ] && { echo; cat "$s"; }; done
  echo
  echo "times (seconds per body run, from $out/times.csv):"
  cat "$out/times.csv"
} > "$out/summary.md"
echo "pioneers: this invocation took ${total} s; $out/summary.md"
