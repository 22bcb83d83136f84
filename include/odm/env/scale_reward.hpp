// ScaleReward<V>: SB3's reward normalisation at the vector level (VecNormalize, reward half).
//
// Each copy keeps a discounted return R <- gamma R + r (raw reward). In training mode the running
// variance of R over all copies and steps is updated with this step's R of every copy, then the
// reward is r / sqrt(var + eps), clipped to +-clip (not centred: the sign of r is kept), and R
// is zeroed for copies whose episode ended. reset() zeroes R. episode(i) keeps the raw return,
// so logs report the task's own numbers. state()/load_state() for checkpoints.
//
// It holds a reference to the inner environment, which must outlive it and must not be stepped
// directly while wrapped.
#pragma once

#include <cmath>
#include <cstdint>
#include <string>

#include "odm/env/running_mean_std.hpp"
#include "odm/env/snapshot.hpp"
#include "odm/env/vector_environment_concept.hpp"

namespace odm::env {

template <VectorEnvironment V>
class ScaleReward {
 public:
  ScaleReward(V& inner, double gamma, double clip = 10.0, double epsilon = 1e-8)
      : inner_(inner), gamma_(gamma), clip_(clip), epsilon_(epsilon), stats_(1) {
    if (!(gamma >= 0 && gamma <= 1))
      throw ValueError("odm::env::ScaleReward: gamma must be in [0, 1], got " +
                       std::to_string(gamma));
    if (!(clip > 0) || !(epsilon >= 0))
      throw ValueError("odm::env::ScaleReward: clip must be positive and epsilon non-negative");
    returns_.setZero(inner.size(), 1);
    rewards_.setZero(inner.size());
  }

  Index size() const { return inner_.size(); }
  const Morphology& morphology() const { return inner_.morphology(); }

  void reset(std::uint64_t seed) {
    inner_.reset(seed);
    returns_.setZero();
    rewards_.setZero();
  }

  void step(const RowMatrix<double>& actions) {
    inner_.step(actions);
    const Eigen::VectorXd& r = inner_.rewards();
    returns_.col(0) = gamma_ * returns_.col(0) + r;
    if (training_) stats_.update(returns_);
    const double scale = 1.0 / std::sqrt(stats_.var()[0] + epsilon_);
    rewards_ = (r * scale).cwiseMax(-clip_).cwiseMin(clip_);
    for (Index i = 0; i < size(); ++i)
      if (inner_.done(i)) returns_(i, 0) = 0;
  }

  const Observation& observation(Index i) const { return inner_.observation(i); }
  const Observation& final_observation(Index i) const { return inner_.final_observation(i); }
  double reward(Index i) const {
    if (i < 0 || i >= size())
      throw ValueError("odm::env::ScaleReward: copy " + std::to_string(i) + " out of range [0, " +
                       std::to_string(size()) + ")");
    return rewards_[i];
  }
  bool terminated(Index i) const { return inner_.terminated(i); }
  bool truncated(Index i) const { return inner_.truncated(i); }
  bool diverged(Index i) const { return inner_.diverged(i); }
  bool done(Index i) const { return inner_.done(i); }
  const EpisodeEnd& episode(Index i) const { return inner_.episode(i); }
  const RowMatrix<double>& flat_observations() const { return inner_.flat_observations(); }
  const Eigen::VectorXd& rewards() const { return rewards_; }

  void set_training(bool training) { training_ = training; }
  bool training() const { return training_; }
  const RunningMeanStd& statistics() const { return stats_; }
  // Data-parallel runs: the statistics count every rank's copies (RunningMeanStd::set_communicator).
  void set_communicator(dist::Communicator* comm) { stats_.set_communicator(comm); }
  RunningMeanStd::State state() const { return stats_.state(); }
  void load_state(const RunningMeanStd::State& s) { stats_.load_state(s); }
  double gamma() const { return gamma_; }
  // The running discounted return of each copy (size() x 1).
  const RowMatrix<double>& discounted_returns() const { return returns_; }

  // Snapshot: the inner environment's, the variance of the returns and every copy's return.
  void save_snapshot(io::StateWriter& w) const
    requires SnapshottableVector<V>
  {
    inner_.save_snapshot(w);
    stats_.save(w, "scale_reward");
    w.f64s("scale_reward.returns", std::span<const double>(returns_.data(), std::size_t(returns_.size())));
  }
  void load_snapshot(io::StateReader& r)
    requires SnapshottableVector<V>
  {
    inner_.load_snapshot(r);
    stats_.load(r, "scale_reward");
    r.f64s("scale_reward.returns", std::span<double>(returns_.data(), std::size_t(returns_.size())));
    rewards_.setZero();
  }

  V& inner() { return inner_; }
  const V& inner() const { return inner_; }

 private:
  V& inner_;
  double gamma_, clip_, epsilon_;
  RunningMeanStd stats_;
  bool training_ = true;
  RowMatrix<double> returns_;  // size() x 1, the layout RunningMeanStd::update takes
  Eigen::VectorXd rewards_;
};

}  // namespace odm::env
