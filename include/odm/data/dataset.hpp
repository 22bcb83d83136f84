// Dataset: one body's offline demonstrations in D4RL's columns, plus the body itself.
//
// Row i is one step: observation, action, reward, and whether the episode ended there by
// termination (terminals) or by a time limit or the end of collection (timeouts). Episodes are
// the runs of rows between such ends, as D4RL defines them; rows after the last end form an open
// final episode (D4RL's files have one). The body's Morphology travels with the data, so the
// flat rows can be put into per-joint grids without knowing where the file came from.
#pragma once

#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include "odm/core/eigen.hpp"
#include "odm/core/error.hpp"
#include "odm/data/statistics.hpp"
#include "odm/env/morphology.hpp"

namespace odm::data {

struct Dataset {
  env::Morphology body;
  std::string pioneer;                  // what made the data (policy, level, seed): free text
  RowMatrix<float> observations;        // N x n_s
  RowMatrix<float> actions;             // N x n_a
  RowMatrix<float> next_observations;   // N x n_s, or 0 x 0 when the source had none
  Eigen::VectorXf rewards;              // N
  std::vector<std::uint8_t> terminals;  // N, 0 or 1
  std::vector<std::uint8_t> timeouts;   // N, 0 or 1
  RowMatrix<float> qpos, qvel;          // N x nq and N x nv (D4RL's infos/), or empty
  Statistics statistics;                // filled by finish(); written with the data

  Index steps() const { return observations.rows(); }
  bool episode_ends_at(Index row) const {
    return terminals[std::size_t(row)] != 0 || timeouts[std::size_t(row)] != 0;
  }

  // Offsets of the episodes: episode e is rows [starts[e], starts[e + 1]). E + 1 entries.
  std::vector<Index> episode_starts() const {
    std::vector<Index> s{0};
    for (Index i = 0; i < steps(); ++i)
      if (episode_ends_at(i) || i + 1 == steps()) s.push_back(i + 1);
    return s;
  }
  Index episodes() const { return Index(episode_starts().size()) - 1; }

  // n rows at the body's widths, every flag cleared, next_observations sized too (values
  // unspecified): one place that knows which columns a dataset of n steps has. Infos stay as
  // they are; statistics are recomputed by finish().
  void resize(Index n) {
    const Index ns = body.flat_obs_size(), na = body.flat_action_size();
    observations.resize(n, ns);
    next_observations.resize(n, ns);
    actions.resize(n, na);
    rewards.resize(n);
    terminals.assign(std::size_t(n), 0);
    timeouts.assign(std::size_t(n), 0);
  }

  // Throws ValueError naming the column, row and column index of the first problem: lengths
  // that differ, widths that are not the body's, flags other than 0/1, NaN or infinity.
  // `where` prefixes the message (the file's name).
  void validate(const std::string& where = "odm::data::Dataset") const;

  // Validates, then computes the statistics. Call after filling the columns.
  void finish(const std::string& where = "odm::data::Dataset") {
    validate(where);
    statistics = compute_statistics(observations, rewards, episode_starts());
  }
};

namespace detail {
inline void check_finite(const std::string& where, const char* key, const float* data, Index rows,
                         Index cols) {
  for (Index r = 0; r < rows; ++r)
    for (Index c = 0; c < cols; ++c)
      if (!std::isfinite(data[r * cols + c]))
        throw ValueError(where + ": '" + key + "' row " + std::to_string(r) + " column " +
                         std::to_string(c) + " is " + std::to_string(data[r * cols + c]) +
                         " (values must be finite)");
}
}  // namespace detail

inline void Dataset::validate(const std::string& where) const {
  body.validate();
  const Index n = steps();
  auto rows = [&](const char* key, Index got) {
    if (got != n)
      throw ValueError(where + ": '" + key + "' has " + std::to_string(got) + " rows, '" +
                       "observations' has " + std::to_string(n));
  };
  auto width = [&](const char* key, Index got, Index want, const char* what) {
    if (got != want)
      throw ValueError(where + ": '" + key + "' has " + std::to_string(got) + " columns, body '" +
                       body.name + "' has " + what + " = " + std::to_string(want));
  };
  width("observations", observations.cols(), body.flat_obs_size(), "n_s");
  rows("actions", actions.rows());
  width("actions", actions.cols(), body.flat_action_size(), "n_a");
  rows("rewards", rewards.size());
  rows("terminals", Index(terminals.size()));
  rows("timeouts", Index(timeouts.size()));
  if (next_observations.size() != 0 || next_observations.rows() != 0) {
    rows("next_observations", next_observations.rows());
    width("next_observations", next_observations.cols(), body.flat_obs_size(), "n_s");
  }
  if (qpos.rows() != 0) rows("infos/qpos", qpos.rows());
  if (qvel.rows() != 0) rows("infos/qvel", qvel.rows());
  for (const auto* flags : {&terminals, &timeouts})
    for (std::size_t i = 0; i < flags->size(); ++i)
      if ((*flags)[i] > 1)
        throw ValueError(where + ": '" + (flags == &terminals ? "terminals" : "timeouts") +
                         "' row " + std::to_string(i) + " is " + std::to_string((*flags)[i]) +
                         " (must be 0 or 1)");
  detail::check_finite(where, "observations", observations.data(), n, observations.cols());
  detail::check_finite(where, "actions", actions.data(), n, actions.cols());
  detail::check_finite(where, "rewards", rewards.data(), n, 1);
  detail::check_finite(where, "next_observations", next_observations.data(),
                       next_observations.rows(), next_observations.cols());
  detail::check_finite(where, "infos/qpos", qpos.data(), qpos.rows(), qpos.cols());
  detail::check_finite(where, "infos/qvel", qvel.data(), qvel.rows(), qvel.cols());
}

}  // namespace odm::data
