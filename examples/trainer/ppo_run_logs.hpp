// The logs of a PPO run, shared by `odm train` and `odm finetune` so both write the same files:
// progress.csv (SB3's columns, the evaluation's, and any a command adds), episodes.csv and
// evaluations.csv (one row per episode, keyed by iteration so a resume drops what a dead run
// wrote), and learning_curve.svg (training return and evaluations against steps).
#pragma once

#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include "odm/io/svg_plot.hpp"
#include "odm/rl/iteration_stats.hpp"
#include "odm/rl/ppo_columns.hpp"
#include "odm/run/progress_log.hpp"

namespace odm::examples {

// One progress row: PPO's iteration and, where one ran, the evaluation.
struct PpoRow {
  rl::IterationStats ppo;
  double eval_return = std::numeric_limits<double>::quiet_NaN();
  double eval_length = std::numeric_limits<double>::quiet_NaN();
};
// SB3's columns, then `extra` (a command's own), then the evaluation's.
inline std::vector<run::Column<PpoRow>> ppo_row_columns(const std::vector<run::Column<PpoRow>>& extra = {}) {
  std::vector<run::Column<PpoRow>> columns;
  for (const auto& c : rl::ppo_columns())
    columns.push_back({c.name, [f = c.value](const PpoRow& r) { return f(r.ppo); }, c.kind});
  columns.insert(columns.end(), extra.begin(), extra.end());
  columns.push_back({"eval/mean_reward", [](const PpoRow& r) { return r.eval_return; }});
  columns.push_back({"eval/mean_ep_length", [](const PpoRow& r) { return r.eval_length; }});
  return columns;
}

// Per-episode logs: the first column is the iteration, so a resume drops what a dead run wrote.
struct EpisodeRow {
  long iteration, timesteps, index;
  double episode_return;
  long length;
};
inline std::vector<run::Column<EpisodeRow>> episode_columns(const char* index_name) {
  return {{"iteration", [](const EpisodeRow& r) { return double(r.iteration); }, run::integer},
          {"total_timesteps", [](const EpisodeRow& r) { return double(r.timesteps); }, run::integer},
          {index_name, [](const EpisodeRow& r) { return double(r.index); }, run::integer},
          {"return", [](const EpisodeRow& r) { return r.episode_return; }},
          {"length", [](const EpisodeRow& r) { return double(r.length); }, run::integer}};
}

// The learning curves: training return (stochastic, last 100 episodes) and evaluations.
inline void write_learning_curve(const run::ProgressLog<PpoRow>& log, const std::string& path,
                                 const std::string& title, long eval_episodes) {
  const auto at = log.column("time/total_timesteps"), ret = log.column("rollout/ep_rew_mean");
  const auto ev = log.column("eval/mean_reward");
  std::vector<double> xs, ys, ex, ey;
  for (std::size_t i = 0; i < at.size(); ++i) {
    if (std::isfinite(ret[i])) xs.push_back(at[i]), ys.push_back(ret[i]);
    if (std::isfinite(ev[i])) ex.push_back(at[i]), ey.push_back(ev[i]);
  }
  io::SvgPlot plot(title, "environment steps", "episode return");
  plot.add("training (stochastic, last 100 episodes)", xs, ys);
  if (!ex.empty()) plot.add("evaluation (deterministic, " + std::to_string(eval_episodes) + " episodes)", ex, ey);
  plot.save(path);
}

}  // namespace odm::examples
