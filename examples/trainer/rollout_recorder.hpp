// RolloutRecorder<V>: a vector-environment wrapper that keeps what each copy saw, raw, for one
// rollout: the observation before each step, the action the environment received (clipped to the
// bounds), the reward, terminated and truncated, and the observation after the step (the ended
// episode's last one where it ended). It sits directly on the body's VectorEnv, under the
// normalisers, so the rows are what a dataset stores (odm collect's medium-replay level) and not
// what the policy saw. Where the copies have a physics state (odm/env/physics_state.hpp: the
// MuJoCo bodies), the state each observation was made in is kept too (D4RL's infos/qpos, qvel).
// Storage for `steps` steps per copy is allocated once; clear() starts the
// next rollout. Everything else is forwarded, snapshots included (exact resume, design 0038).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "odm/core/error.hpp"
#include "odm/env/physics_state.hpp"
#include "odm/env/snapshot.hpp"
#include "odm/env/vector_environment_concept.hpp"

namespace odm::examples {

template <env::VectorEnvironment V>
class RolloutRecorder {
 public:
  // Row (copy i, step t) of every column is i * steps + t.
  struct Rollout {
    Index copies = 0, steps = 0;
    RowMatrix<float> observations, actions, next_observations;
    RowMatrix<float> qpos, qvel;  // rows x nq, rows x nv; 0 columns without physics states
    std::vector<float> rewards;
    std::vector<std::uint8_t> terminals, timeouts;
  };

  RolloutRecorder(V& inner, Index steps) : inner_(inner) {
    const env::Morphology& m = inner.morphology();
    r_.copies = inner.size(), r_.steps = steps;
    const Index rows = r_.copies * steps;
    r_.observations.setZero(rows, m.flat_obs_size());
    r_.next_observations.setZero(rows, m.flat_obs_size());
    r_.actions.setZero(rows, m.flat_action_size());
    const env::PhysicsSize ps = env::physics_size_of(inner);
    r_.qpos.setZero(rows, ps.positions);
    r_.qvel.setZero(rows, ps.velocities);
    scratch_.assign(std::size_t(ps.positions + ps.velocities), 0.0);
    r_.rewards.assign(std::size_t(rows), 0.f);
    r_.terminals.assign(std::size_t(rows), 0);
    r_.timeouts.assign(std::size_t(rows), 0);
  }

  Index size() const { return inner_.size(); }
  const env::Morphology& morphology() const { return inner_.morphology(); }
  void reset(std::uint64_t seed) { inner_.reset(seed); }
  void step(const RowMatrix<double>& actions) {
    if (t_ >= r_.steps)
      throw UsageError("odm::examples::RolloutRecorder: more than " + std::to_string(r_.steps) +
                       " steps without clear()");
    const Index N = size();
    for (Index i = 0; i < N; ++i) {
      const Index row = i * r_.steps + t_;
      r_.observations.row(row) = inner_.flat_observations().row(i).template cast<float>();
      if (actions.rows() == N && actions.cols() == r_.actions.cols())
        r_.actions.row(row) = actions.row(i).template cast<float>();
      if constexpr (env::VectorWithPhysicsState<V>)
        env::physics_state_as_float(inner_, i, scratch_, r_.qpos.row(row).data(), r_.qvel.row(row).data());
    }
    inner_.step(actions);  // a bad action throws here, before anything below is kept
    for (Index i = 0; i < N; ++i) {
      const Index row = i * r_.steps + t_;
      const std::size_t k = std::size_t(row);
      r_.rewards[k] = float(inner_.reward(i));
      r_.terminals[k] = inner_.terminated(i) ? 1 : 0;
      r_.timeouts[k] = !inner_.terminated(i) && inner_.truncated(i) ? 1 : 0;
      if (inner_.done(i))
        r_.next_observations.row(row) = inner_.final_observation(i).flat.transpose().template cast<float>();
      else
        r_.next_observations.row(row) = inner_.flat_observations().row(i).template cast<float>();
    }
    ++t_;
  }

  const env::Observation& observation(Index i) const { return inner_.observation(i); }
  const env::Observation& final_observation(Index i) const { return inner_.final_observation(i); }
  double reward(Index i) const { return inner_.reward(i); }
  bool terminated(Index i) const { return inner_.terminated(i); }
  bool truncated(Index i) const { return inner_.truncated(i); }
  bool diverged(Index i) const { return inner_.diverged(i); }
  bool done(Index i) const { return inner_.done(i); }
  const env::EpisodeEnd& episode(Index i) const { return inner_.episode(i); }
  const RowMatrix<double>& flat_observations() const { return inner_.flat_observations(); }
  const Eigen::VectorXd& rewards() const { return inner_.rewards(); }

  void save_snapshot(io::StateWriter& w) const
    requires env::SnapshottableVector<V>
  {
    inner_.save_snapshot(w);
  }
  void load_snapshot(io::StateReader& r)
    requires env::SnapshottableVector<V>
  {
    inner_.load_snapshot(r);
  }

  // The rollout so far: complete once steps() steps were made since clear().
  const Rollout& rollout() const { return r_; }
  Index recorded() const { return t_; }
  void clear() { t_ = 0; }

 private:
  V& inner_;
  Rollout r_;
  std::vector<double> scratch_;  // one copy's physics state in double
  Index t_ = 0;
};

}  // namespace odm::examples
