#!/usr/bin/env bash
# odm finetune on many Unimal bodies at once (docs/finetuning.md, "Many bodies at once"), in
# seconds: a tiny ODM model trained from scratch on three Unimal bodies through one padded layout
#   * the folder form and the comma-separated form of --unimal name the same three bodies;
#   * progress.csv carries the mean over bodies, body_returns.csv rows of each body, episodes.csv
#     and evaluations.csv the body of every row, bodies.csv their names; the final evaluation is
#     printed per body and on average, and odm eval of the checkpoint repeats it per body;
#   * timing.csv splits each iteration's rollout into environment and acting time, and the log
#     prints the run's shares;
#   * a run stopped by a (simulated) Ctrl-C and resumed writes what the uninterrupted run writes;
#   * bad input (--body beside a set, a folder without bodies) is refused by name.
# Usage: finetune_bodies.sh <odm> <unimal xml folder>
set -euo pipefail
odm="$1" xml="$2"
dir="$(mktemp -d)"
trap 'rm -rf "$dir"' EXIT
mkdir -p "$dir/set" "$dir/empty"
files=()
for f in $(ls "$xml" | sort | head -3); do ln -s "$xml/$f" "$dir/set/$f"; files+=("$xml/$f"); done
list="$(IFS=,; echo "${files[*]}")"
common=(--model tiny --steps 768 --envs 4 --steps-per-env 64 --minibatch 64 --epochs 1 --eval-episodes 2)
fail() { echo "finetune_bodies: $1"; [ -n "${2:-}" ] && cat "$2"; exit 1; }

"$odm" finetune --unimal "$dir/set" "${common[@]}" --out "$dir/a" > "$dir/a.log" 2>&1 || fail "run failed" "$dir/a.log"
grep -q "3 bodies at once" "$dir/a.log" || fail "not 3 bodies" "$dir/a.log"
grep -q "evaluation at step 768 (2 episodes a body, deterministic): mean over 3 bodies" "$dir/a.log" || fail "no final evaluation" "$dir/a.log"
[ "$(grep -c '^  body [0-2] unimal-' "$dir/a.log")" = 6 ] || fail "not every body evaluated at start and end" "$dir/a.log"
[ "$(wc -l < "$dir/a/bodies.csv")" = 4 ] || fail "bodies.csv" "$dir/a/bodies.csv"
head -1 "$dir/a/body_returns.csv" | grep -qx "iteration,total_timesteps,body,return,length,episodes" || fail "body_returns.csv header" "$dir/a/body_returns.csv"
[ "$(tail -n +2 "$dir/a/body_returns.csv" | cut -d, -f3 | sort -u | wc -l)" -ge 2 ] || fail "body_returns.csv rows of fewer than 2 bodies" "$dir/a/body_returns.csv"
head -1 "$dir/a/progress.csv" | grep -q "rollout/body_mean_return,rollout/bodies_seen" || fail "progress.csv lacks the body mean"
[ "$(tail -n +2 "$dir/a/evaluations.csv" | cut -d, -f4 | sort -u | tr '\n' ' ')" = "0 1 2 " ] || fail "evaluations.csv bodies" "$dir/a/evaluations.csv"
timing() {  # $1: a run folder whose timing.csv has one row per iteration, the parts within the rollout
  python3 - "$1" <<'PY'
import csv, sys
d = sys.argv[1]
rows = list(csv.DictReader(open(f"{d}/timing.csv")))
want = ["iteration", "total_timesteps", "rollout_seconds", "env_seconds", "acting_seconds", "update_seconds"]
if not rows or list(rows[0]) != want:
    sys.exit(f"timing.csv: no rows or header is not {want}")
if [int(r["iteration"]) for r in rows] != list(range(1, len(rows) + 1)):
    sys.exit("timing.csv: not one row per iteration")
if len(rows) != sum(1 for _ in open(f"{d}/progress.csv")) - 1:
    sys.exit("timing.csv and progress.csv have different row counts")
for r in rows:
    env, act, roll, upd = (float(r[k]) for k in ("env_seconds", "acting_seconds", "rollout_seconds", "update_seconds"))
    if not (env > 0 and act > 0 and upd > 0 and env + act <= roll):
        sys.exit(f"timing.csv: row {r} is not environment + acting within the rollout, all positive")
PY
}
timing "$dir/a" || fail "timing.csv" "$dir/a/timing.csv"
grep -q "time: rollouts .* (environment .* s, acting .* s, other .* s), updates .* s; shares: environment" "$dir/a.log" ||
  fail "no time split in the log" "$dir/a.log"

# The comma-separated form: the same run.
"$odm" finetune --unimal "$list" "${common[@]}" --out "$dir/b" > "$dir/b.log" 2>&1 || fail "list run failed" "$dir/b.log"
same() {  # $1 $2: run folders whose logs agree, time columns aside
  python3 - "$1" "$2" <<'PY'
import csv, sys
for f in ["progress.csv", "episodes.csv", "body_returns.csv", "evaluations.csv"]:
    rows = [list(csv.DictReader(open(f"{d}/{f}"))) for d in sys.argv[1:3]]
    strip = lambda r: {k: v for k, v in r.items() if k not in ("time/fps", "time/time_elapsed")}
    if len(rows[0]) != len(rows[1]) or any(strip(x) != strip(y) for x, y in zip(*rows)):
        sys.exit(f"{f} differs between {sys.argv[1]} and {sys.argv[2]}")
PY
}
same "$dir/a" "$dir/b" || fail "the folder and the list differ"

# Stopped after iteration 1 and resumed: the uninterrupted run's files.
"$odm" finetune --unimal "$dir/set" "${common[@]}" --out "$dir/c" --debug-stop-after 1 > "$dir/c.log" 2>&1 && fail "no stop" "$dir/c.log"
"$odm" finetune --resume "$dir/c/checkpoint.safetensors" --out "$dir/c" > "$dir/c2.log" 2>&1 || fail "resume failed" "$dir/c2.log"
grep -q "continues exactly" "$dir/c2.log" || fail "not resumed" "$dir/c2.log"
same "$dir/a" "$dir/c" || fail "the resumed run differs"
timing "$dir/c" || fail "timing.csv of the resumed run" "$dir/c/timing.csv"

"$odm" eval --checkpoint "$dir/a/checkpoint.safetensors" --episodes 2 > "$dir/eval.log" 2>&1 || fail "eval failed" "$dir/eval.log"
grep -q "mean over 3 bodies: return" "$dir/eval.log" || fail "eval: no mean" "$dir/eval.log"

"$odm" finetune --unimal "$dir/set" --body hopper "${common[@]}" --out "$dir/x" > "$dir/x.log" 2>&1 && fail "--body accepted"
grep -q "\-\-body and a --unimal set do not go together" "$dir/x.log" || fail "--body refusal" "$dir/x.log"
"$odm" finetune --unimal "$dir/empty" "${common[@]}" --out "$dir/y" > "$dir/y.log" 2>&1 && fail "an empty folder accepted"
grep -q "no .xml files in" "$dir/y.log" || fail "empty folder refusal" "$dir/y.log"
echo "finetune bodies: ok"
