// RolloutBuffer: one PPO iteration's experience, T steps of N copies, allocated once, and each
// sample's context window (docs/design/0041).
//
// Sample rows are ordered step-major: row t * N + i is copy i at step t, so the N rows of one
// step are contiguous and are written by one batched policy call. Per-sample scalars (rewards,
// values, log-probs, advantages, ...) are T x N matrices in the same order.
//
// Windows: a policy of context H sees, at step t, copy i's steps t - H + 1 .. t. The buffer keeps
// the observations and executed actions of the H - 1 steps before the rollout (the end of the
// previous one) in front of its own, and per sample how many earlier steps of its episode the
// window holds (its age, at most H - 1); a window step further back is invalid. Acting, the
// minibatches and the bootstrap values all read windows through fill_window, so a minibatch
// sample sees exactly the window the rollout acted on. With H = 1 there is no history: nothing
// is carried, nothing is snapshotted, and a window is the sample's observation row.
// Each sample also knows its step within its episode (0 at the episode's first step, counted
// across rollouts), which windows hand on as their timesteps (ODM's timestep embedding reads the
// episode step, as in pretraining), and the executed action of every step is kept (ODM's
// finetuning imitates it, docs/design/0066).
//
// A truncated episode is bootstrapped with V(final observation). Those observations are kept
// here and valued after the rollout, in batches, with the same (not yet updated) parameters:
// the same numbers as valuing them on the spot, without a policy call per truncation.
#pragma once

#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <cstddef>
#include <vector>

#include "odm/io/state_stream.hpp"
#include "odm/rl/gae.hpp"
#include "odm/rl/observation_window.hpp"

namespace odm::rl {

template <class S>
class RolloutBuffer {
 public:
  RolloutBuffer(Index steps, Index copies, Index observation_size, Index action_size,
                Index context = 1)
      : steps_(steps), copies_(copies), history_(context - 1) {
    if (steps <= 0 || copies <= 0 || observation_size <= 0 || action_size <= 0 || context <= 0)
      throw ValueError("odm::rl::RolloutBuffer: steps, copies, observation and action sizes and "
                       "context must be positive (got " + std::to_string(steps) + ", " +
                       std::to_string(copies) + ", " + std::to_string(observation_size) + ", " +
                       std::to_string(action_size) + ", " + std::to_string(context) + ")");
    refuse_if_too_large(steps, copies, observation_size, action_size, context);
    const Index n = steps * copies;
    window_observations_.setZero((history_ + steps) * copies, observation_size);
    window_actions_.setZero((history_ + steps) * copies, action_size);
    ages_.assign(std::size_t(n), 0);
    carried_ages_.assign(std::size_t(copies), 0);
    episode_steps_.assign(std::size_t(n), 0);
    carried_steps_.assign(std::size_t(copies), 0);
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

  // The bytes the buffer allocates. A buffer beyond 80% of the machine's memory is refused by
  // name before anything is allocated (not a std::bad_alloc, or the OOM killer, later).
  static double bytes_needed(Index steps, Index copies, Index observation_size, Index action_size,
                             Index context = 1) {
    const double n = double(steps) * double(copies), w = n + double(context - 1) * double(copies);
    const double obs = double(observation_size), act = double(action_size);
    return double(sizeof(S)) * (w * obs + w * act + 3 * n * act + n * obs) +
           n * (6 * sizeof(double) + sizeof(StepEnd) + 3 * sizeof(Index));
  }
  static void refuse_if_too_large(Index steps, Index copies, Index observation_size,
                                  Index action_size, Index context) {
    const double bytes = bytes_needed(steps, copies, observation_size, action_size, context);
    const double memory = double(::sysconf(_SC_PHYS_PAGES)) * double(::sysconf(_SC_PAGE_SIZE));
    if (memory > 0 && bytes > 0.8 * memory) {
      char text[200];
      std::snprintf(text, sizeof text, "needs %.1f GiB, more than 80%% of this machine's %.1f GiB",
                    bytes / double(1 << 30), memory / double(1 << 30));
      throw ValueError("odm::rl::RolloutBuffer: " + std::to_string(steps) + " steps x " +
                       std::to_string(copies) + " copies (steps_per_env x copies) " + text);
    }
  }

  Index steps() const { return steps_; }
  Index copies() const { return copies_; }
  Index samples() const { return steps_ * copies_; }
  Index context() const { return history_ + 1; }
  Index observation_size() const { return window_observations_.cols(); }
  Index action_size() const { return actions.cols(); }
  Index row(Index t, Index i) const { return t * copies_ + i; }

  // The policy's inputs of the rollout's samples (T * N rows, after any normalisation), and
  // the N rows of step t.
  auto observations() const { return window_observations_.bottomRows(samples()); }
  auto observations_at(Index t) const { return window_observations_.middleRows(ext(t), copies_); }
  auto actions_at(Index t) { return actions.middleRows(t * copies_, copies_); }
  auto means_at(Index t) { return means.middleRows(t * copies_, copies_); }
  auto log_stds_at(Index t) { return log_stds.middleRows(t * copies_, copies_); }
  // Earlier steps of sample (t, i)'s episode in its window (0 .. H - 1).
  Index age(Index t, Index i) const { return ages_[std::size_t(row(t, i))]; }
  // Sample (t, i)'s step within its episode (0 at its first step).
  Index episode_step(Index t, Index i) const { return episode_steps_[std::size_t(row(t, i))]; }
  // The action the environment executed at sample row k (clipped to the bounds).
  auto executed_action(Index k) const { return window_actions_.row(history_ * copies_ + k); }

  // Starts a new rollout: forgets the truncations of the last one and carries its last H - 1
  // steps in front of the new one.
  void clear() {
    if (filled_) carry_history();
    filled_ = true;
    truncations_ = 0;
    std::fill(ends.begin(), ends.end(), StepEnd::none);
  }
  // Every copy starts a new episode at step 0 of the next rollout (the environment was reset).
  void restart_episodes() {
    std::fill(carried_ages_.begin(), carried_ages_.end(), Index(0));
    std::fill(carried_steps_.begin(), carried_steps_.end(), Index(0));
    filled_ = false;
  }

  // Step t's observations (N x n_s), read after the steps before it have recorded their ends.
  template <class D>
  void store_observations(Index t, const Eigen::MatrixBase<D>& observations) {
    window_observations_.middleRows(ext(t), copies_) = observations.template cast<S>();
    for (Index i = 0; i < copies_; ++i) {
      ages_[std::size_t(row(t, i))] = next_age(t - 1, i);
      episode_steps_[std::size_t(row(t, i))] = next_step(t - 1, i);
    }
  }
  // The actions the environment executed at step t (clipped): later windows' previous actions.
  template <class D>
  void store_executed_actions(Index t, const Eigen::MatrixBase<D>& executed) {
    window_actions_.middleRows(ext(t), copies_) = executed.template cast<S>();
  }

  // Sample b of `out` becomes copy i's window whose current step is step t (0 <= t <= T; t = T
  // is the step after the rollout), with observation `current` and `age` earlier steps of its
  // episode, the current one being step `step` of its episode. Steps before t come from the buffer.
  template <class D>
  void fill_window(Index t, Index i, Index age, Index step, const Eigen::MatrixBase<D>& current,
                   ObservationWindow<S>& out, Index b) const {
    const Index H = history_ + 1;
    for (Index h = 0; h < H; ++h) {
      const Index back = H - 1 - h;  // steps before the current one
      const bool valid = back <= age;
      out.valid(b, h) = valid;
      out.timesteps(b, h) = valid ? step - back : 0;
      auto obs = out.flat.row(b * H + h);
      if (back == 0)
        obs = current.template cast<S>();
      else if (valid)
        obs = window_observations_.row(ext(t - back) + i);
      else
        obs.setZero();
      if (history_ == 0) continue;
      auto previous = out.previous_actions.row(b * H + h);
      if (h > 0 && back + 1 <= age)  // the step before it is in the window and the episode
        previous = window_actions_.row(ext(t - back - 1) + i);
      else
        previous.setZero();
    }
  }
  // The window sample (t, i) was acted on.
  void fill_window(Index t, Index i, ObservationWindow<S>& out, Index b) const {
    fill_window(t, i, age(t, i), episode_step(t, i), window_observations_.row(ext(t) + i), out, b);
  }
  // The N windows of step t, one per copy.
  void fill_step_windows(Index t, ObservationWindow<S>& out) const {
    for (Index i = 0; i < copies_; ++i) fill_window(t, i, out, i);
  }
  // Copy i's window after the rollout's last step, whose current observation is `observation`.
  template <class D>
  void fill_next_window(Index i, const Eigen::MatrixBase<D>& observation,
                        ObservationWindow<S>& out, Index b) const {
    fill_window(steps_, i, next_age(steps_ - 1, i), next_step(steps_ - 1, i), observation, out, b);
  }
  // The window that ends in the k-th kept truncation's final observation.
  void fill_truncated_window(Index k, ObservationWindow<S>& out, Index b) const {
    const Index r = truncated_row(k), t = r / copies_, i = r % copies_;
    fill_window(t + 1, i, std::min(age(t, i) + 1, history_), episode_step(t, i) + 1,
                truncated_observations_.row(k), out, b);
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

  // What the next rollout's windows need from before it (H > 1 only: a one-step window has no
  // history, and nothing is written): the last H - 1 steps' observations and executed actions
  // and each copy's age. For an exact resume (docs/design/0038).
  void save_history(io::StateWriter& w) const {
    if (history_ == 0) return;
    const Index from = filled_ ? steps_ : 0;  // where the next rollout's history stands now
    w.u64("rollout.context", std::uint64_t(history_ + 1));
    for (Index i = 0; i < copies_; ++i)
      w.u64("rollout.age", std::uint64_t(filled_ ? next_age(steps_ - 1, i)
                                                  : carried_ages_[std::size_t(i)]));
    for (Index i = 0; i < copies_; ++i)
      w.u64("rollout.episode_step", std::uint64_t(filled_ ? next_step(steps_ - 1, i)
                                                           : carried_steps_[std::size_t(i)]));
    const auto obs = window_observations_.middleRows(from * copies_, history_ * copies_);
    const auto act = window_actions_.middleRows(from * copies_, history_ * copies_);
    const std::vector<double> o(obs.data(), obs.data() + obs.size());  // float -> double: exact
    const std::vector<double> a(act.data(), act.data() + act.size());
    w.f64s("rollout.history_observations", o);
    w.f64s("rollout.history_actions", a);
  }
  void load_history(io::StateReader& r) {
    if (history_ == 0) return;
    const std::uint64_t h = r.u64("rollout.context");
    if (h != std::uint64_t(history_ + 1))
      throw ValueError(r.what() + ": field 'rollout.context' is " + std::to_string(h) +
                       ", this policy's context is " + std::to_string(history_ + 1));
    for (Index i = 0; i < copies_; ++i)
      carried_ages_[std::size_t(i)] = Index(r.count("rollout.age", std::int64_t(history_)));
    for (Index i = 0; i < copies_; ++i)
      carried_steps_[std::size_t(i)] = Index(r.count("rollout.episode_step", std::int64_t(1) << 40));
    auto obs = window_observations_.topRows(history_ * copies_);
    auto act = window_actions_.topRows(history_ * copies_);
    std::vector<double> o(std::size_t(obs.size())), a(std::size_t(act.size()));
    r.f64s("rollout.history_observations", o);
    r.f64s("rollout.history_actions", a);
    for (Index k = 0; k < obs.size(); ++k) obs.data()[k] = S(o[std::size_t(k)]);
    for (Index k = 0; k < act.size(); ++k) act.data()[k] = S(a[std::size_t(k)]);
    filled_ = false;  // the loaded history is already in front of the next rollout
  }

  // Per sample row (T * N rows).
  RowMatrix<S> actions;       // as sampled, before clipping to the action bounds
  RowMatrix<S> means;         // the rollout policy's action mean ...
  RowMatrix<S> log_stds;      // ... and log-std, for the KL penalty
  // Per (step, copy), T x N.
  RowMatrix<double> log_probs, values, rewards, final_values, advantages, returns;
  std::vector<StepEnd> ends;  // T * N, step-major
  Eigen::VectorXd last_values;  // N: V(observation after the last step)

 private:
  // First row of step t (-(H - 1) <= t < T) in the window storage.
  Index ext(Index t) const { return (t + history_) * copies_; }
  // The age of copy i's step t + 1 (t = -1: the rollout's first step).
  Index next_age(Index t, Index i) const {
    if (t < 0) return carried_ages_[std::size_t(i)];
    if (ends[std::size_t(row(t, i))] != StepEnd::none) return 0;
    return std::min(age(t, i) + 1, history_);
  }
  // The episode step of copy i's step t + 1 (t = -1: the rollout's first step).
  Index next_step(Index t, Index i) const {
    if (t < 0) return carried_steps_[std::size_t(i)];
    if (ends[std::size_t(row(t, i))] != StepEnd::none) return 0;
    return episode_step(t, i) + 1;
  }
  // The last H - 1 steps move in front of the rollout (overlapping when T < H - 1: the copy
  // runs forwards from a later source, which is safe), and the ages roll on.
  void carry_history() {
    for (Index i = 0; i < copies_; ++i) carried_steps_[std::size_t(i)] = next_step(steps_ - 1, i);
    if (history_ == 0) return;
    for (Index i = 0; i < copies_; ++i) carried_ages_[std::size_t(i)] = next_age(steps_ - 1, i);
    const Index from = steps_ * copies_, rows = history_ * copies_;
    for (RowMatrix<S>* m : {&window_observations_, &window_actions_})
      std::copy(m->data() + from * m->cols(), m->data() + (from + rows) * m->cols(), m->data());
  }

  Index steps_, copies_;
  Index history_;  // H - 1
  RowMatrix<S> window_observations_;  // (H - 1 + T) * N rows: the carried steps, then the rollout's
  RowMatrix<S> window_actions_;       // the same rows, executed actions
  std::vector<Index> ages_;           // T * N
  std::vector<Index> carried_ages_;   // N: the age of each copy's first step in this rollout
  std::vector<Index> episode_steps_;  // T * N: each sample's step within its episode
  std::vector<Index> carried_steps_;  // N: the episode step of each copy's first step here
  bool filled_ = false;               // a rollout was stored since the history was last set
  RowMatrix<S> truncated_observations_;
  std::vector<Index> truncated_rows_;
  Index truncations_ = 0;
};

}  // namespace odm::rl
