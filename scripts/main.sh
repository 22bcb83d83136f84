#!/usr/bin/env bash
# The README's main job: ODM's whole pipeline in a quick form (issue 16 point 7; docs/design/0036).
#   1. collect  small pioneer sets (odm collect: a PPO pioneer, then D4RL's five levels) on
#               hopper and walker2d
#   2. pretrain a small ODM on them, walker2d's stage (its five levels) then hopper's (expert,
#               medium-expert, medium) (odm pretrain)
#   3. on hopper, at one environment-step budget: finetune ODM from the pretrained model, ODM
#               wo pretrain (the same command from scratch) and PPO-MLP (odm train)
#   4. evaluate each (odm eval, deterministic) and print one table with every phase's wall time
# Two lanes share the 2 cores: A collects, pretrains and finetunes ODM; B, which needs no data,
# trains wo pretrain and PPO-MLP beside it. Every phase is one process on one core.
# Resumable: a phase that finished (OUT/<phase>.done) is skipped on a rerun, one that was
# interrupted continues from its checkpoint; Ctrl-C or kill stops both lanes at their next
# iteration boundary with a checkpoint saved.
#
#   bash scripts/main.sh               # the ODM pipeline, seed 0, into out/main/seed0
#   SEED=1 bash scripts/main.sh        # another seed (every phase's seed), into out/main/seed1
#   bash scripts/main.sh --ppo [ARGS]  # the PPO-MLP hopper job instead (scripts/ppo_hopper.sh)
#
# Environment: SEED (0), OUT (out/main/seed$SEED), STEPS (the finetuning budget of all three,
# default 40960), EPISODES (evaluation episodes, 100), ODM (an odm binary: skips the package
# check and the build), QUICK=tiny (seconds-long sizes: the plumbing test, not a result).
set -euo pipefail
cd "$(dirname "$0")/.."
if [ "${1:-}" = "--ppo" ]; then shift; exec bash scripts/ppo_hopper.sh "$@"; fi
[ $# -eq 0 ] || { echo "main.sh: unknown argument '$1' (only --ppo; settings are environment variables, see the header)" >&2; exit 2; }

seed=${SEED:-0}
out=${OUT:-out/main/seed$seed}
quick=${QUICK:-}
[[ "$seed" =~ ^[0-9]+$ ]] || { echo "main.sh: SEED '$seed' is not a whole number" >&2; exit 2; }
case "$quick" in ""|tiny) ;; *) echo "main.sh: QUICK '$quick' unknown (allowed: tiny, or unset)" >&2; exit 2 ;; esac

if [ -n "${ODM:-}" ]; then
  odm=$ODM
  [ -x "$odm" ] || { echo "main.sh: ODM=$odm is not an executable" >&2; exit 2; }
else
  source scripts/packages.sh
  ensure_packages cmake make g++ libeigen3-dev libmujoco-dev libhdf5-dev libosmesa6-dev ffmpeg
  cmake --preset quickstart >/dev/null
  echo "building the trainer (odm_trainer, quickstart preset; about 1.3 min on 2 idle cores from clean)"
  t0=$(date +%s)
  cmake --build build/quickstart --target odm_trainer -j"$(nproc)"
  echo "build: $(( $(date +%s) - t0 )) s"
  odm=build/quickstart/examples/odm
fi
odm="$(cd "$(dirname "$odm")" && pwd)/$(basename "$odm")"

# Sizes (docs/design/0036 says why these). QUICK=tiny: every phase a few seconds.
if [ "$quick" = tiny ]; then
  steps=${STEPS:-1024}; episodes=${EPISODES:-3}
  pioneer=(--steps 4096 --steps-per-env 256 --envs 2 --level-steps 1500 --snapshot-every 1024 --snapshot-episodes 2)
  pioneer_walker=("${pioneer[@]}")
  stage_walker="640 samples"; stage_hopper="640 samples"; model=tiny
  ft=(--envs 2 --steps_per_env 256 --minibatch 64 --epochs 2 --eval_episodes 2)
  ppo=(--steps-per-env 256 --eval-every 0)
else
  steps=${STEPS:-40960}; episodes=${EPISODES:-100}
  pioneer=(--steps 150000 --level-steps 20000 --snapshot-every 10240 --snapshot-episodes 5)
  pioneer_walker=(--steps 100000 --level-steps 20000 --snapshot-every 10240 --snapshot-episodes 5)
  stage_walker="16000 samples"; stage_hopper="32000 samples"; model=small
  ft=(--eval_episodes 10)
  ppo=(--eval-every 0)
fi
[[ "$steps" =~ ^[0-9]+$ && "$steps" -gt 0 ]] || { echo "main.sh: STEPS '$steps' is not a positive whole number" >&2; exit 2; }
[[ "$episodes" =~ ^[0-9]+$ && "$episodes" -gt 0 ]] || { echo "main.sh: EPISODES '$episodes' is not a positive whole number" >&2; exit 2; }
mkdir -p "$out"
out="$(cd "$out" && pwd)"
start=$(date +%s)
echo "main job: ODM on hopper, seed $seed, finetuning budget $steps steps, $episodes evaluation episodes, into $out${quick:+ (QUICK=$quick: plumbing sizes, not a result)}"

stamp() { local s=$(( $(date +%s) - start )); printf '%d:%02d' $((s / 60)) $((s % 60)); }
load() { cut -d' ' -f1 /proc/loadavg; }

phase() {  # phase NAME FUNCTION: runs FUNCTION once into OUT/NAME.log; OUT/NAME.done records it
  local name="$1" fn="$2" done="$out/$1.done" log="$out/$1.log"
  if [ -f "$done" ]; then echo "[$(stamp)] $name: done earlier ($(cat "$done"))"; return 0; fi
  [ -z "${stopped:-}" ] || return 1  # a stop came between phases
  echo "$name" > "$out/lane-${lane}.now"
  echo "[$(stamp)] $name: started (log $log)"
  local l0 rc=0 TIMEFORMAT='%R %U %S'; l0=$(load)
  # one line per run of the phase (a stopped one continues on a rerun): wall, user, sys seconds
  { time "$fn" >> "$log" 2>&1; } 2>> "$out/$name.time" || rc=$?
  if [ "$rc" -ne 0 ]; then
    rm -f "$out/lane-${lane}.now"
    echo "[$(stamp)] $name: stopped (status $rc); the end of $log:" >&2
    tail -n 5 "$log" >&2
    return 1
  fi
  # wall and CPU (user + sys) seconds: on a shared machine the CPU time is what an idle one needs
  awk -v l0="$l0" -v l1="$(load)" 'NF == 3 { w += $1; c += $2 + $3; n++ }
    END { runs = ""; if (n > 1) runs = ", " n " runs"; printf "%.0f s (CPU %.0f s%s), load %s -> %s\n", w, c, runs, l0, l1 }' \
    "$out/$name.time" > "$done"
  rm -f "$out/lane-${lane}.now"
  echo "[$(stamp)] $name: done in $(cat "$done")"
}

collect() {  # collect BODY ARGS...: odm collect, continued with --resume if begun
  local body="$1" dir="$out/pioneers/$1"; shift
  if [ -f "$dir/collect.txt" ]; then
    nice "$odm" collect --body "$body" "$@" --seed "$seed" --threads 1 --resume "$dir"
  else
    nice "$odm" collect --body "$body" "$@" --seed "$seed" --threads 1 --out "$dir" --overwrite
  fi
}
collect_hopper() { collect hopper "${pioneer[@]}"; }
collect_walker2d() { collect walker2d "${pioneer_walker[@]}"; }

pretrain() {  # walker2d's stage, then hopper's: the finetuning body last, so no later stage erodes it
  local dir="$out/pretrain"
  if [ -f "$dir/checkpoint.safetensors" ]; then
    nice "$odm" pretrain --resume "$dir/checkpoint.safetensors" --out "$dir" --threads 1
    return
  fi
  {
    echo "preset = default"
    echo "model = $model"
    echo "seed = $seed"
    echo "paper_order = false"
    echo "validate_every = 250"
    echo "checkpoint_every = 250"
    for stage in walker2d hopper; do
      echo "[stage $stage]"
      if [ "$stage" = hopper ]; then echo "budget = $stage_hopper"; else echo "budget = $stage_walker"; fi
      # hopper, the finetuning body: its three better levels only (docs/design/0036: with random
      # and medium-replay in its stage the pretrained hopper fell at once in one of two probes)
      levels="expert medium-expert medium medium-replay random"
      [ "$stage" = hopper ] && levels="expert medium-expert medium"
      for level in $levels; do
        echo "dataset = pioneers/$stage/$level.hdf5 $level"
      done
    done
  } > "$out/pretrain.cfg"
  nice "$odm" pretrain --config "$out/pretrain.cfg" --out "$dir" --threads 1 --overwrite
}

finetune() {  # finetune DIR ARGS...: odm finetune on hopper, continued with --resume if begun
  local dir="$1"; shift
  if [ -f "$dir/checkpoint.safetensors" ]; then
    nice "$odm" finetune --resume "$dir/checkpoint.safetensors" --out "$dir" --threads 1
  else
    nice "$odm" finetune --body hopper "$@" --steps "$steps" --seed "$seed" "${ft[@]}" \
      --checkpoint_every 8192 --threads 1 --out "$dir" --overwrite
  fi
}
finetune_odm() { finetune "$out/odm" --from "$out/pretrain/checkpoint.safetensors"; }
finetune_wo_pretrain() { finetune "$out/wo-pretrain" --model "$model"; }  # the pretrained model's sizes

ppo_mlp() {  # odm train with hopper's shipped settings (SB3's PPO), at the same budget
  local dir="$out/ppo-mlp" args=(--body hopper --steps "$steps" --seed "$seed" "${ppo[@]}" --threads 1
                                 --checkpoint-every 8192)
  if [ -f "$dir/checkpoint.safetensors" ]; then
    nice "$odm" train "${args[@]}" --resume "$dir/checkpoint.safetensors" --out "$dir"
  else
    nice "$odm" train "${args[@]}" --out "$dir" --overwrite
  fi
}

evaluate() {  # one deterministic evaluation per checkpoint, the same seeds for each
  for run in odm wo-pretrain ppo-mlp; do
    "$odm" eval --checkpoint "$out/$run/checkpoint.safetensors" --episodes "$episodes" > "$out/$run/eval.txt"
    # sampled actions too: a finetuned ODM's sampled policy can score far from its mean action's
    "$odm" eval --checkpoint "$out/$run/checkpoint.safetensors" --episodes "$episodes" --stochastic \
      > "$out/$run/eval-stochastic.txt"
    cat "$out/$run/eval.txt" "$out/$run/eval-stochastic.txt"
  done
  "$odm" eval --checkpoint "$out/pretrain/checkpoint.safetensors" --body hopper --episodes "$episodes" \
    > "$out/pretrain/eval.txt"
  cat "$out/pretrain/eval.txt"
}

# A lane's shell waits for its command on a stop signal (the command saves and exits), so the
# phase's time line is still written; then the lane ends.
lane_a() { lane=A; trap 'stopped=1' INT TERM HUP; phase collect-hopper collect_hopper && phase collect-walker2d collect_walker2d &&
           phase pretrain pretrain && phase finetune-odm finetune_odm; }
lane_b() { lane=B; trap 'stopped=1' INT TERM HUP; phase finetune-wo-pretrain finetune_wo_pretrain && phase ppo-mlp ppo_mlp; }

# The lanes run in process groups of their own (job control), so a signal here reaches both whole.
set -m
lane_a & pid_a=$!
lane_b & pid_b=$!
set +m
stop() {
  echo "[$(stamp)] stopping: both lanes save a checkpoint at their iteration's end; rerun the same command to continue" >&2
  kill -TERM -- "-$pid_a" "-$pid_b" 2>/dev/null || true
  wait "$pid_a" "$pid_b" 2>/dev/null || true
  while kill -0 -- "-$pid_a" 2>/dev/null || kill -0 -- "-$pid_b" 2>/dev/null; do sleep 0.2; done
  exit 130
}
trap stop INT TERM HUP

# A progress line every 20 s: each running phase's newest log line.
# (never fails: under set -e and pipefail an empty log, grep selecting nothing, must not end the job)
last_line() { { tail -c 2000 "$1" 2>/dev/null | tr '\r' '\n' | grep -v '^\s*$' | tail -n 1 | cut -c1-110; } || true; }
while kill -0 "$pid_a" 2>/dev/null || kill -0 "$pid_b" 2>/dev/null; do
  for _ in $(seq 20); do
    sleep 1
    kill -0 "$pid_a" 2>/dev/null || kill -0 "$pid_b" 2>/dev/null || break
  done
  for l in A B; do
    name=$(cat "$out/lane-$l.now" 2>/dev/null || true)
    if [ -n "$name" ]; then line=$(last_line "$out/$name.log"); echo "[$(stamp)] load $(load) | $name: ${line:-starting}"; fi
  done
done
status=0
wait "$pid_a" || status=1
wait "$pid_b" || status=1
trap - INT TERM HUP
[ "$status" -eq 0 ] || { echo "main.sh: a phase failed (above); fix it and rerun: finished phases are kept" >&2; exit 1; }

lane=main
phase evaluate evaluate

# The table. odm eval prints "..., N episodes (deterministic): return M +- S, length L +- D".
ret() { sed -n 's/.*: return \([-0-9.e+]*\) +- \([0-9.e+]*\), length \([0-9.e+]*\).*/\1 +- \2 (length \3)/p' "$1" | tail -n 1; }
start_ret() { sed -n 's/^evaluation at step 0 ([0-9]* episodes, deterministic): return \([-0-9.e+]*\) +- \([0-9.e+]*\).*/\1 +- \2/p' "$1" | head -n 1; }
wall() { sed 's/, load .*//' "$out/$1.done"; }  # "W s (CPU C s[, N runs])"
{
  echo
  echo "ODM quick pipeline on hopper, seed $seed: $steps finetuning steps each, $episodes deterministic episodes (odm eval; sampled actions: --stochastic)"
  echo
  echo "| run | return after $steps steps | sampled actions | at step 0 (finetune's evaluation) | wall time |"
  echo "|---|---|---|---|---|"
  echo "| ODM (pretrained, then finetuned) | $(ret "$out/odm/eval.txt") | $(ret "$out/odm/eval-stochastic.txt") | $(start_ret "$out/finetune-odm.log") | $(wall finetune-odm) |"
  echo "| ODM wo pretrain | $(ret "$out/wo-pretrain/eval.txt") | $(ret "$out/wo-pretrain/eval-stochastic.txt") | $(start_ret "$out/finetune-wo-pretrain.log") | $(wall finetune-wo-pretrain) |"
  echo "| PPO-MLP | $(ret "$out/ppo-mlp/eval.txt") | $(ret "$out/ppo-mlp/eval-stochastic.txt") | | $(wall ppo-mlp) |"
  echo "| (ODM pretrained, wo finetune) | $(ret "$out/pretrain/eval.txt") | | | |"
  echo
  echo "phases (wall time, load average at start -> end; lanes A and B ran side by side):"
  for p in collect-hopper collect-walker2d pretrain finetune-odm finetune-wo-pretrain ppo-mlp evaluate; do
    echo "  $p: $(cat "$out/$p.done")"
  done
  cpu() { local t=0 p; for p in "$@"; do t=$(awk -v t="$t" 'NF == 3 { t += $2 + $3 } END { print t }' "$out/$p.time"); done; echo "$t"; }
  a=$(cpu collect-hopper collect-walker2d pretrain finetune-odm); b=$(cpu finetune-wo-pretrain ppo-mlp); e=$(cpu evaluate)
  awk -v a="$a" -v b="$b" -v e="$e" 'BEGIN { m = a > b ? a : b;
    printf "CPU time: lane A %.0f s, lane B %.0f s, evaluation %.0f s; on 2 idle cores about %.0f s (the longer lane, then the evaluation)\n", a, b, e, m + e }'
  echo "this invocation: $(( $(date +%s) - start )) s (a phase's times add up all its runs)"
} | tee "$out/table.md"
