#!/usr/bin/env bash
# The runs behind docs/pretraining.md's results, ready for when the pioneers' datasets exist
# (`odm collect`, issue 14): the default curriculum at 3 seeds, the paper preset, the ablations on
# the same budget, then the pretrained model alone ("wo finetune": 100 deterministic episodes on
# every pretraining body) beside Random, and forgetting (each body's validation MSE at the end
# against right after its own stage).
#
#   scripts/pretrain_results.sh DATA_DIR [OUT_DIR] [BUDGET_PER_STAGE]
#
# DATA_DIR holds <body>-<level>.hdf5 or <body>/<level>.hdf5 (the folders scripts/pioneers.sh
# writes; D4RL layout with odm's body metadata), body one of hopper,
# halfcheetah, walker2d, ant, unimal-<name> (every Unimal file joins one stage), level one of
# expert, medium-expert, medium, medium-replay, random. BUDGET_PER_STAGE: samples (default 200000).
# The Unimal datasets may live in a folder of their own: UNIMAL_DATA_DIR (default DATA_DIR), in
# either form (unimal-<name>-<level>.hdf5, or pioneers.sh's unimal-<name>/<level>.hdf5). Their
# env= is unimal:<path of the body's xml>, what odm eval and odm pretrain's checkpoints need: the
# folder's collect.txt says it; for a bare file, <name>.xml is looked up in $ODM_UNIMAL_DIR/xml,
# data/unimal-100/xml, ../shared/data/unimal-100/xml.
# Environment: ODM (default build/release/examples/odm), SEEDS (default "0 1 2"), THREADS (1: on this
# shared 2-core machine 2 kernel threads ran 2.8x slower than 1, docs/pretraining.md).
set -euo pipefail
data="$(cd "$1" && pwd)"
udata="$(cd "${UNIMAL_DATA_DIR:-$data}" && pwd)"
root="$(cd "$(dirname "$0")/.." && pwd)"
out="${2:-runs/pretrain-results}"
budget="${3:-200000}"
odm="${ODM:-build/release/examples/odm}"
seeds="${SEEDS:-0 1 2}"
threads="${THREADS:-1}"
mkdir -p "$out"

# The config: one stage per body family found, in any order (the curriculum sorts them).
cfg="$out/curriculum.cfg"
{
  echo "# written by scripts/pretrain_results.sh from $data"
  for body in hopper halfcheetah walker2d ant; do
    # <body>-<level>.hdf5, or odm collect's folders: <body>/<level>.hdf5 (scripts/pioneers.sh)
    files=$(ls "$data"/$body-*.hdf5 "$data"/$body/*.hdf5 2>/dev/null || true)
    [ -n "$files" ] || continue
    echo "[stage $body]"
    echo "budget = $budget samples"
    for f in $files; do
      level=$(basename "$f" .hdf5); level=${level#$body-}
      echo "dataset = $f $level env=$body"
    done
  done
  # Unimal: unimal-<name>-<level>.hdf5 files, or pioneers.sh's unimal-<name>/<level>.hdf5 folders.
  files=$(ls "$udata"/unimal-*.hdf5 "$udata"/unimal-*/*.hdf5 2>/dev/null || true)
  if [ -n "$files" ]; then
    echo "[stage unimal]"
    echo "budget = $budget samples"
    for f in $files; do
      if [ "$(dirname "$f")" = "$udata" ]; then  # unimal-<name>-<level>.hdf5
        stem=$(basename "$f" .hdf5); stem=${stem#unimal-}; level=""
        for l in medium-replay medium-expert expert medium random; do  # longest first: medium-* end in a level too
          case "$stem" in *-"$l") level=$l; name=${stem%-"$l"}; break ;; esac
        done
        [ -n "$level" ] || { echo "pretrain_results.sh: $f: the name ends in no level" >&2; exit 2; }
        xml=""
        for d in "${ODM_UNIMAL_DIR:-}" "$root/data/unimal-100" "$root/../shared/data/unimal-100"; do
          [ -n "$d" ] && [ -f "$d/xml/$name.xml" ] && { xml="$(cd "$d/xml" && pwd)/$name.xml"; break; }
        done
        [ -n "$xml" ] || { echo "pretrain_results.sh: $f: no $name.xml in the Unimal folders (set ODM_UNIMAL_DIR)" >&2; exit 2; }
        env="unimal:$xml"
      else  # unimal-<name>/<level>.hdf5: odm collect's folder says which body
        level=$(basename "$f" .hdf5)
        env=$(sed -n 's/^body = //p' "$(dirname "$f")/collect.txt" 2>/dev/null || true)
        case "$env" in unimal:*) ;; *) echo "pretrain_results.sh: $(dirname "$f")/collect.txt names no Unimal body" >&2; exit 2 ;; esac
      fi
      echo "dataset = $f $level env=$env"
    done
  fi
} > "$cfg"
grep -q '^\[stage' "$cfg" || { echo "no <body>-<level>.hdf5 files in $data"; exit 2; }
cat "$cfg"

run() {  # run NAME ARGS...: one pretraining run, timed, resumable after an interruption
  local name="$1"; shift
  local dir="$out/$name"
  if [ -f "$dir/checkpoint.safetensors" ] && ! grep -q '^done' "$dir/log.txt" 2>/dev/null; then
    "$odm" pretrain --resume "$dir/checkpoint.safetensors" --out "$dir" --threads "$threads" | tee -a "$dir/log.txt"
  elif [ ! -f "$dir/checkpoint.safetensors" ]; then
    mkdir -p "$dir"
    /usr/bin/time -f "wall %e s" "$odm" pretrain --config "$cfg" --out "$dir" --threads "$threads" "$@" 2>&1 | tee "$dir/log.txt"
  fi
}
for s in $seeds; do run "default-seed$s" --seed "$s"; done
run no-curriculum-seed0 --no-curriculum --seed 0
run no-prompt-seed0 --no-prompt --seed 0
run no-prediction-seed0 --no-prediction --seed 0
run step-tokens-seed0 --layout step_tokens --seed 0
# The paper preset last: its model is some 10x slower per sample than the default's.
run paper-seed0 --preset paper --seed 0

# Wo finetune: every run's final model on every body, 100 deterministic episodes; Random beside it.
summary="$out/summary.md"
echo "| run | body | return (100 episodes, deterministic) |" > "$summary"
echo "|---|---|---:|" >> "$summary"
for dir in "$out"/*/; do
  [ -f "$dir/checkpoint.safetensors" ] || continue
  "$odm" eval --checkpoint "$dir/checkpoint.safetensors" --episodes 100 --json > "$dir/eval.jsonl"
  /usr/bin/python3 - "$dir" >> "$summary" <<'PY'
import json, os, sys
d = sys.argv[1]
for line in open(os.path.join(d, "eval.jsonl")):
    r = json.loads(line)
    print(f"| {os.path.basename(d.rstrip('/'))} | {r['body']} | {r['mean_return']:.1f} +- {r['std_return']:.1f} |")
PY
done
for body in $(grep -o 'env=[^ ]*' "$cfg" | sort -u | cut -d= -f2); do
  "$odm" eval --algo random --body "$body" --episodes 100 --json |
    /usr/bin/python3 -c "import json,sys; r=json.load(sys.stdin); print(f\"| Random | {r['body']} | {r['mean_return']:.1f} +- {r['std_return']:.1f} |\")" >> "$summary"
done

# Forgetting in returns: each default run's stage checkpoint on its own body, right after its stage.
echo -e "\n| run | body | return right after its own stage (100 episodes) |\n|---|---|---:|" >> "$summary"
for dir in "$out"/default-seed*/; do
  for ck in "$dir"stage-*.safetensors; do
    [ -f "$ck" ] || continue
    body=$(basename "$ck" .safetensors); body=${body#stage-*-}
    [ "$body" = unimal ] && continue  # a family, not one body
    "$odm" eval --checkpoint "$ck" --body "$body" --episodes 100 --json |
      /usr/bin/python3 -c "import json,sys; r=json.load(sys.stdin); print(f\"| $(basename "$dir") | {r['body']} | {r['mean_return']:.1f} +- {r['std_return']:.1f} |\")" >> "$summary"
  done
done

# Forgetting: per dataset, validation action MSE right after its stage against at the end.
echo -e "\n| run | dataset | action MSE after its stage | at the end |\n|---|---|---:|---:|" >> "$summary"
for dir in "$out"/default-seed*/; do
  /usr/bin/python3 - "$dir" >> "$summary" <<'PY'
import csv, os, re, sys
d = sys.argv[1]
stages = []
for line in open(os.path.join(d, "log.txt")):
    m = re.match(r"  stage (\d+) (\S+): batches (\d+)\.\.(\d+):(.*)", line)
    if m and (int(m.group(4)) + 1, m.group(2)) not in [(e, f) for e, f in stages]:
        stages.append((int(m.group(4)) + 1, m.group(2)))  # a resumed run's log repeats them
rows = list(csv.DictReader(open(os.path.join(d, "validation.csv"))))
cfg = open(os.path.join(d, "settings.cfg")).read().splitlines()
# Datasets by index, named <body>-<level> or <body>/<level>: basenames alone repeat across bodies.
paths = [l.split()[2] for l in cfg if l.startswith("dataset = ")]
envs = [next((w[4:] for w in l.split() if w.startswith("env=")), "") for l in cfg if l.startswith("dataset = ")]
last = max(int(r["batch"]) for r in rows)
for end, family in stages:
    for i, (path, env) in enumerate(zip(paths, envs)):
        if env.split(":")[0] != family and not env.startswith(family):
            continue
        name = os.path.basename(os.path.dirname(path)) + "/" + os.path.basename(path)
        after = [r for r in rows if int(r["dataset"]) == i and int(r["batch"]) == end]
        final = [r for r in rows if int(r["dataset"]) == i and int(r["batch"]) == last]
        if after and final:
            print(f"| {os.path.basename(d.rstrip('/'))} | {name} | {float(after[0]['action_mse']):.4f} | {float(final[0]['action_mse']):.4f} |")
PY
done
cat "$summary"
