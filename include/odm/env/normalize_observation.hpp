// NormalizeObservation<V>: running normalisation of the flat observation at the vector level,
// one set of statistics shared by all copies (SB3's VecNormalize, observation half).
//
// After each reset()/step() of the inner vector environment, in training mode the statistics are
// updated with the batch of observations it returned (post-autoreset, as SB3 does; final
// observations are normalised but not counted), then every observation is rewritten as
// clip((flat - mean) / sqrt(var + eps), +-clip). The grid and exteroception are rebuilt from the
// normalised flat vector through the morphology's layout, so both forms agree (masked cells stay
// 0). freeze with set_training(false) for evaluation; state()/load_state() for checkpoints.
// Given `normalized_columns` c, only the first c flat entries are counted and rewritten, the rest
// pass through: the many-bodies layout (padded_layout.hpp) puts proprioception first and its
// exteroception and padding flags after it, and MetaMorph normalises proprioception only.
//
// It holds a reference to the inner environment, which must outlive it and must not be stepped
// directly while wrapped.
#pragma once

#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include "odm/env/running_mean_std.hpp"
#include "odm/env/snapshot.hpp"
#include "odm/env/vector_environment_concept.hpp"

namespace odm::env {

template <VectorEnvironment V>
class NormalizeObservation {
 public:
  explicit NormalizeObservation(V& inner, double clip = 10.0, double epsilon = 1e-8)
      : NormalizeObservation(inner, clip, epsilon, inner.morphology().flat_obs_size()) {}
  NormalizeObservation(V& inner, double clip, double epsilon, Index normalized_columns)
      : inner_(inner), clip_(clip), epsilon_(epsilon), stats_(normalized_columns) {
    if (!(clip > 0) || !(epsilon >= 0))
      throw ValueError("odm::env::NormalizeObservation: clip must be positive and epsilon "
                       "non-negative");
    if (normalized_columns < 0 || normalized_columns > inner.morphology().flat_obs_size())
      throw ValueError("odm::env::NormalizeObservation: normalized_columns " +
                       std::to_string(normalized_columns) + " outside [0, " +
                       std::to_string(inner.morphology().flat_obs_size()) + "]");
    const std::size_t n = std::size_t(inner.size());
    observations_.resize(n);
    finals_.resize(n);
    for (Observation& o : observations_) o.resize(inner.morphology());
    for (Observation& o : finals_) o.resize(inner.morphology());
    flat_.setZero(inner.size(), inner.morphology().flat_obs_size());
  }

  Index size() const { return inner_.size(); }
  const Morphology& morphology() const { return inner_.morphology(); }

  void reset(std::uint64_t seed) {
    inner_.reset(seed);
    refresh(false);
  }
  void step(const RowMatrix<double>& actions) {
    inner_.step(actions);
    refresh(true);
  }

  const Observation& observation(Index i) const { return observations_[at(i)]; }
  const Observation& final_observation(Index i) const { return finals_[at(i)]; }
  double reward(Index i) const { return inner_.reward(i); }
  bool terminated(Index i) const { return inner_.terminated(i); }
  bool truncated(Index i) const { return inner_.truncated(i); }
  bool diverged(Index i) const { return inner_.diverged(i); }
  bool done(Index i) const { return inner_.done(i); }
  const EpisodeEnd& episode(Index i) const { return inner_.episode(i); }
  const RowMatrix<double>& flat_observations() const { return flat_; }
  const Eigen::VectorXd& rewards() const { return inner_.rewards(); }

  // Training mode updates the statistics; evaluation (false) only applies them.
  void set_training(bool training) { training_ = training; }
  bool training() const { return training_; }
  const RunningMeanStd& statistics() const { return stats_; }
  // Data-parallel runs: the statistics count every rank's copies (RunningMeanStd::set_communicator).
  void set_communicator(dist::Communicator* comm) { stats_.set_communicator(comm); }
  RunningMeanStd::State state() const { return stats_.state(); }
  void load_state(const RunningMeanStd::State& s) { stats_.load_state(s); }
  Index normalized_columns() const { return stats_.dim(); }  // the first ones; the rest pass
  double clip() const { return clip_; }
  double epsilon() const { return epsilon_; }

  // Normalises one observation in place with the current statistics (without updating them).
  void normalize(Observation& o) const {
    if (o.flat.size() != inner_.morphology().flat_obs_size())
      throw ShapeError("odm::env::NormalizeObservation::normalize: observation has " +
                       std::to_string(o.flat.size()) + " flat entries, expected " +
                       std::to_string(inner_.morphology().flat_obs_size()));
    const Index c = stats_.dim();
    o.flat.head(c) = ((o.flat.head(c) - stats_.mean()).array() /
                      (stats_.var().array() + epsilon_).sqrt())
                         .cwiseMax(-clip_)
                         .cwiseMin(clip_)
                         .matrix();
    unflatten(o);
  }

  // Snapshot: the inner environment's, then the statistics; the normalised observations are
  // recomputed from them exactly as refresh() computed them.
  void save_snapshot(io::StateWriter& w) const
    requires SnapshottableVector<V>
  {
    inner_.save_snapshot(w);
    stats_.save(w, "normalize_observation");
  }
  void load_snapshot(io::StateReader& r)
    requires SnapshottableVector<V>
  {
    inner_.load_snapshot(r);
    stats_.load(r, "normalize_observation");
    const bool training = training_;
    training_ = false;  // rebuild the observations without counting them again
    refresh(false);
    training_ = training;
  }

  V& inner() { return inner_; }
  const V& inner() const { return inner_; }

 private:
  std::size_t at(Index i) const {
    if (i < 0 || i >= size())
      throw ValueError("odm::env::NormalizeObservation: copy " + std::to_string(i) +
                       " out of range [0, " + std::to_string(size()) + ")");
    return std::size_t(i);
  }

  void refresh(bool stepped) {
    if (training_) stats_.update(inner_.flat_observations().leftCols(stats_.dim()));
    for (Index i = 0; i < size(); ++i) {
      Observation& o = observations_[std::size_t(i)];
      o.flat = inner_.flat_observations().row(i).transpose();
      normalize(o);
      flat_.row(i) = o.flat.transpose();
      if (stepped && inner_.done(i)) {
        Observation& f = finals_[std::size_t(i)];
        f.flat = inner_.final_observation(i).flat;
        normalize(f);
      }
    }
  }

  // Grid and exteroception from the flat vector, through the layout.
  void unflatten(Observation& o) const {
    const Morphology& m = inner_.morphology();
    o.joints.setZero();
    o.extero.setZero();
    for (Index k = 0; k < m.flat_obs_size(); ++k) {
      const FlatObsEntry& e = m.flat_obs[std::size_t(k)];
      (e.source == FlatObsEntry::Source::joint ? o.joints(e.joint, e.feature)
                                               : o.extero[e.feature]) = o.flat[k];
    }
  }

  V& inner_;
  double clip_, epsilon_;
  RunningMeanStd stats_;
  bool training_ = true;
  std::vector<Observation> observations_, finals_;
  RowMatrix<double> flat_;
};

}  // namespace odm::env
