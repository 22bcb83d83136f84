// The columns of a PPO run's progress log, named as Stable-Baselines3 logs them, so tools that
// read SB3's progress.csv read ours. One table writes the header and every row and parses the
// file on resume (run::ProgressLog).
#pragma once

#include <vector>

#include "odm/rl/iteration_stats.hpp"
#include "odm/run/progress_log.hpp"

namespace odm::rl {

inline std::vector<run::Column<IterationStats>> ppo_columns() {
  using S = IterationStats;
  return {
      {"time/iterations", [](const S& s) { return double(s.iteration); }, run::integer},
      {"time/total_timesteps", [](const S& s) { return double(s.total_timesteps); }, run::integer},
      {"time/fps", [](const S& s) { return s.fps; }},
      {"time/time_elapsed", [](const S& s) { return s.time_elapsed; }},
      {"rollout/ep_rew_mean", [](const S& s) { return s.ep_rew_mean; }},
      {"rollout/ep_len_mean", [](const S& s) { return s.ep_len_mean; }},
      {"train/approx_kl", [](const S& s) { return s.approx_kl; }},
      {"train/clip_fraction", [](const S& s) { return s.clip_fraction; }},
      {"train/clip_range", [](const S& s) { return s.clip_range; }},
      {"train/entropy_loss", [](const S& s) { return s.entropy_loss; }},
      {"train/explained_variance", [](const S& s) { return s.explained_variance; }},
      {"train/learning_rate", [](const S& s) { return s.learning_rate; }},
      {"train/loss", [](const S& s) { return s.loss; }},
      {"train/n_updates", [](const S& s) { return double(s.n_updates); }, run::integer},
      {"train/policy_gradient_loss", [](const S& s) { return s.policy_gradient_loss; }},
      {"train/std", [](const S& s) { return s.std; }},
      {"train/value_loss", [](const S& s) { return s.value_loss; }},
  };
}

}  // namespace odm::rl
