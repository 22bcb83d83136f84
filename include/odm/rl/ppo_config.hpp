// PPO's settings and the two presets: `sb3` (stable-baselines3's defaults, the tuned default
// that learns) and `paper` (the ODM paper's hyperparameter table). Which one produced a result
// is part of the result: log preset_name with it.
#pragma once

#include <cmath>
#include <cstdint>
#include <string>

#include "odm/rl/ppo_loss.hpp"

namespace odm::rl {

struct PpoConfig {
  std::string preset_name = "sb3";
  Index steps_per_env = 2048;  // T: rollout length of each copy per iteration (SB3 n_steps)
  Index minibatch = 64;        // samples per gradient step (SB3 batch_size)
  int epochs = 10;             // passes over the rollout per iteration
  double lr = 3e-4;
  bool anneal_lr = false;      // linear from lr to 0 over the run (CleanRL); SB3: constant
  // MetaMorph's schedule (its utils/optimizer.py get_iter_lr): a half cosine from lr to 0 over
  // the run's iterations, the first warmup_iterations scaled by a factor rising linearly from
  // warmup_factor to 1. Exclusive with anneal_lr.
  bool cosine_lr = false;
  int warmup_iterations = 0;
  double warmup_factor = 0.1;
  double gamma = 0.99;
  double lambda = 0.95;        // GAE
  PpoLossOptions loss{};       // eps, value clip, beta, eta_A, eta_C, entropy
  bool normalize_advantage = true;  // per minibatch, as SB3
  double max_grad_norm = 0.5;  // global gradient-norm clip; 0: off
  double target_kl = 0.0;      // > 0: end the iteration's epochs once approx_kl > 1.5 target_kl
  double adam_eps = 1e-5;
  double weight_decay = 0.0;   // decoupled (AdamW)
  // Data-parallel shards (docs/design/0064): the copies split into this many equal blocks, each
  // with its own RNG stream for actions and shuffling; a minibatch takes an equal share from
  // every shard. 1 is the plain trainer; a run over R ranks needs shards a multiple of R, and
  // one rank with the same shards gives the same run.
  int shards = 1;
  // Applied by whoever builds the environment (the vector env's normalisation wrappers), kept
  // here so a preset is complete. SB3 normalises nothing unless the environment is wrapped in
  // VecNormalize; rl-baselines3-zoo's MuJoCo entries ask for it (normalize: true), and so do the
  // trainer's body files (examples/trainer/settings/).
  bool normalize_observations = false;
  bool normalize_rewards = false;
  double normalization_clip = 10.0;

  // SB3's PPO defaults (stable_baselines3/ppo/ppo.py; docs/guide.md lists them), the default:
  // 2048 steps per update (of 1 copy, SB3's n_envs default), batch 64, 10 epochs, lr 3e-4,
  // gamma 0.99, GAE 0.95, clip 0.2, vf 0.5, grad norm 0.5, no normalisation.
  static PpoConfig sb3() { return PpoConfig{}; }

  // The paper's table: gamma 0.90, eps 0.1, beta 0.1, lambda 0.1, eta_A -1, eta_C 0.1, finetuning
  // lr 5e-4, Adam with weight decay 0.01, T = 1000 per actor. What the paper leaves open
  // (minibatch, epochs, clipping of gradients) is SB3's; observations and rewards are normalised
  // as zoo's MuJoCo entries do (and as this trainer has always run this preset).
  static PpoConfig paper() {
    PpoConfig c;
    c.preset_name = "paper";
    c.steps_per_env = 1000;
    c.lr = 5e-4;
    c.gamma = 0.90;
    c.lambda = 0.1;
    c.loss = {.clip = 0.1, .clip_value = 0.0, .kl_coef = 0.1, .actor_coef = -1.0,
              .critic_coef = 0.1, .entropy_coef = 0.0};
    c.weight_decay = 0.01;
    c.normalize_observations = c.normalize_rewards = true;
    return c;
  }

  // MetaMorph's PPO (agrimgupta92/metamorph config.py; FACTS.md): 32 copies (the caller's) x
  // 2560 steps, minibatch 5120, 8 epochs, Adam lr 3e-4 (eps 1e-5) on a cosine with 5 warm-up
  // iterations from 0.1, clip 0.2 for the ratio and the value, gamma 0.99, lambda 0.95, grad norm
  // 0.5, no entropy bonus; its value loss 0.5 * VALUE_COEF 0.5 = 0.25 of the squared error; it
  // ends an iteration's update once a minibatch's approx KL passes 0.2 (here 1.5 x target_kl).
  // Observations (proprioception only) and rewards normalised, as its VecNormalize does.
  static PpoConfig metamorph() {
    PpoConfig c;
    c.preset_name = "metamorph";
    c.steps_per_env = 2560;
    c.minibatch = 5120;
    c.epochs = 8;
    c.lr = 3e-4;
    c.cosine_lr = true;
    c.warmup_iterations = 5;
    c.warmup_factor = 0.1;
    c.loss = {.clip = 0.2, .clip_value = 0.2, .kl_coef = 0.0, .actor_coef = -1.0,
              .critic_coef = 0.25, .entropy_coef = 0.0};
    c.target_kl = 0.2 / 1.5;
    c.normalize_observations = c.normalize_rewards = true;
    return c;
  }

  // Throws ValueError naming the first bad setting.
  void validate() const {
    auto bad = [](const std::string& what) { throw ValueError("odm::rl::PpoConfig: " + what); };
    if (steps_per_env < 1) bad("steps_per_env must be at least 1");
    if (minibatch < 1) bad("minibatch must be at least 1");
    if (epochs < 1) bad("epochs must be at least 1");
    if (!(lr >= 0 && std::isfinite(lr))) bad("lr must be finite and >= 0");
    if (!(gamma >= 0 && gamma <= 1)) bad("gamma must lie in [0, 1]");
    if (!(lambda >= 0 && lambda <= 1)) bad("lambda must lie in [0, 1]");
    if (!(max_grad_norm >= 0)) bad("max_grad_norm must be >= 0 (0: off)");
    if (!(target_kl >= 0)) bad("target_kl must be >= 0 (0: off)");
    if (!(adam_eps > 0)) bad("adam_eps must be > 0");
    if (!(weight_decay >= 0)) bad("weight_decay must be >= 0");
    if (!(normalization_clip > 0)) bad("normalization_clip must be > 0");
    if (shards < 1) bad("shards must be at least 1");
    if (anneal_lr && cosine_lr) bad("anneal_lr and cosine_lr exclude each other");
    if (warmup_iterations < 0) bad("warmup_iterations must be >= 0");
    if (!(warmup_factor >= 0 && warmup_factor <= 1)) bad("warmup_factor must lie in [0, 1]");
    if (minibatch % shards != 0)
      bad("minibatch " + std::to_string(minibatch) + " must be a multiple of shards " +
          std::to_string(shards) + " (each shard gives an equal share)");
    loss.validate();
  }
};

// A preset by name ("sb3" or "paper"); anything else is a ValueError listing both.
inline PpoConfig ppo_preset(const std::string& name) {
  if (name == "sb3" || name == "default") return PpoConfig::sb3();
  if (name == "paper") return PpoConfig::paper();
  if (name == "metamorph") return PpoConfig::metamorph();
  throw ValueError("odm::rl::ppo_preset: unknown preset '" + name + "' (known: sb3, paper, metamorph)");
}

}  // namespace odm::rl
