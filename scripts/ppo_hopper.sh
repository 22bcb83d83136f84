#!/usr/bin/env bash
# The PPO-MLP hopper job (the README's main job before ODM's; also `bash scripts/main.sh --ppo`):
# build the example trainer `odm` with the MuJoCo bodies, train PPO-MLP on hopper for 1M
# environment steps (1-2 minutes on 2 cores here), then evaluate the policy for 100
# deterministic episodes and say where the learning curve is.
# Settings: scripts/results/hopper.cfg (SB3's defaults); seed 0. Environment overrides:
# STEPS (default 1000000), OUT (default out/hopper). Extra arguments go to `odm train`.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/packages.sh
ensure_packages cmake make g++ libeigen3-dev libmujoco-dev libosmesa6-dev ffmpeg
STEPS=${STEPS:-1000000}
OUT=${OUT:-out/hopper}
cmake --preset quickstart >/dev/null
cmake --build build/quickstart --target odm_trainer -j"$(nproc)"
odm=build/quickstart/examples/odm
"$odm" train --body hopper --steps "$STEPS" --seed 0 --envs 2 --threads 2 \
  --config scripts/results/hopper.cfg --out "$OUT" --overwrite "$@"
"$odm" eval --checkpoint "$OUT/checkpoint.safetensors" --episodes 100
"$odm" render --checkpoint "$OUT/checkpoint.safetensors" --out "$OUT/render"
echo "learning curve: $OUT/learning_curve.svg (per-iteration log: $OUT/progress.csv)"
echo "pictures: $OUT/render/keyframes.png (seconds 1 to 5) and $OUT/render/video.mp4"
echo "expected with the defaults (1M steps, seed 0; measured on the 2-core dev machine: 44-61 s of training, 101-127 s beside other jobs):"
echo "  return 3387.823 +- 561.525, length 913.4 +- 165.6 (rl-baselines3-zoo at 1M: 2410); other CPUs round differently"
