// RolloutBuffer: one PPO iteration's experience, T steps of N copies, allocated once.
//
// Sample rows are ordered step-major: row t * N + i is copy i at step t, so the N rows of one
// step are contiguous and are written by one batched policy call. Per-sample scalars (rewards,
// values, log-probs, advantages, ...) are T x N matrices in the same order.
//
// A truncated episode is bootstrapped with V(final observation). Those observations are kept
// here and valued after the rollout, in batches, with the same (not yet updated) parameters:
// the same numbers as valuing them on the spot, without a policy call per truncation.
#pragma once

#include <algorithm>
#include <cstddef>
#include <vector>

#include "odm/rl/gae.hpp"

namespace odm::rl {

template <class S>
class RolloutBuffer {
 public:
  RolloutBuffer(Index steps, Index copies, Index observation_size, Index action_size)
      : steps_(steps), copies_(copies) {
    if (steps <= 0 || copies <= 0 || observation_size <= 0 || action_size <= 0)
      throw ValueError("odm::rl::RolloutBuffer: steps, copies, observation and action sizes "
                       "must be positive (got " + std::to_string(steps) + ", " +
                       std::to_string(copies) + ", " + std::to_string(observation_size) + ", " +
                       std::to_string(action_size) + ")");
    const Index n = steps * copies;
    observations.setZero(n, observation_size);
    actions.setZero(n, action_size);
    means.setZero(n, action_size);
    log_stds.setZero(n, action_size);
    for (RowMatrix<double>* m :
         {&log_probs, &values, &rewards, &final_values, &advantages, &returns})
      m->setZero(steps, copies);
    ends.assign(std::size_t(n), StepEnd::none);
    last_values.setZero(copies);
    truncated_observations_.setZero(n, observation_size);
    truncated_rows_.assign(std::size_t(n), 0);
  }

  Index steps() const { return steps_; }
  Index copies() const { return copies_; }
  Index samples() const { return steps_ * copies_; }
  Index observation_size() const { return observations.cols(); }
  Index action_size() const { return actions.cols(); }
  Index row(Index t, Index i) const { return t * copies_ + i; }

  // The N sample rows of step t.
  auto observations_at(Index t) { return observations.middleRows(t * copies_, copies_); }
  auto actions_at(Index t) { return actions.middleRows(t * copies_, copies_); }
  auto means_at(Index t) { return means.middleRows(t * copies_, copies_); }
  auto log_stds_at(Index t) { return log_stds.middleRows(t * copies_, copies_); }

  // Starts a new rollout: forgets the truncations of the last one.
  void clear() {
    truncations_ = 0;
    std::fill(ends.begin(), ends.end(), StepEnd::none);
  }

  // Copy i's episode ended by termination at step t (no bootstrap).
  void record_termination(Index t, Index i) { ends[std::size_t(row(t, i))] = StepEnd::terminated; }

  // Copy i's episode was truncated at step t; keep its final observation for bootstrapping.
  template <class D>
  void record_truncation(Index t, Index i, const Eigen::MatrixBase<D>& final_observation) {
    ends[std::size_t(row(t, i))] = StepEnd::truncated;
    truncated_observations_.row(truncations_) = final_observation.template cast<S>();
    truncated_rows_[std::size_t(truncations_)] = row(t, i);
    ++truncations_;
  }
  Index truncations() const { return truncations_; }
  // Rows [begin, begin + count) of the kept final observations, and the sample row of each.
  auto truncated_observations(Index begin, Index count) const {
    return truncated_observations_.middleRows(begin, count);
  }
  Index truncated_row(Index k) const { return truncated_rows_[std::size_t(k)]; }
  void set_final_value(Index k, double v) {
    final_values.data()[truncated_row(k)] = v;
  }

  // Fills advantages and returns from rewards, values, ends, final and last values.
  void compute_advantages(double gamma, double lambda) {
    compute_gae({rewards, values, ends, final_values, last_values}, gamma, lambda, advantages,
                returns);
  }

  // Per sample row (T * N rows).
  RowMatrix<S> observations;  // the policy's input (after any observation normalisation)
  RowMatrix<S> actions;       // as sampled, before clipping to the action bounds
  RowMatrix<S> means;         // the rollout policy's action mean ...
  RowMatrix<S> log_stds;      // ... and log-std, for the KL penalty
  // Per (step, copy), T x N.
  RowMatrix<double> log_probs, values, rewards, final_values, advantages, returns;
  std::vector<StepEnd> ends;  // T * N, step-major
  Eigen::VectorXd last_values;  // N: V(observation after the last step)

 private:
  Index steps_, copies_;
  RowMatrix<S> truncated_observations_;
  std::vector<Index> truncated_rows_;
  Index truncations_ = 0;
};

}  // namespace odm::rl
