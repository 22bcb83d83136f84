// What an environment hands back: one observation (per-joint grid and flat vector), the result
// of a step, and what a finished episode reports. The layouts come from the body's Morphology.
#pragma once

#include "odm/core/eigen.hpp"
#include "odm/env/morphology.hpp"

namespace odm::env {

// One observation, in both forms: the per-joint grid (masked cells are 0) with exteroception, and
// the flat vector in the body's Gymnasium order.
struct Observation {
  RowMatrix<double> joints;   // K x n
  Eigen::VectorXd extero;     // x
  Eigen::VectorXd flat;       // n_s

  void resize(const Morphology& m) {
    joints.setZero(m.joints, m.obs_per_joint);
    extero.setZero(m.extero);
    flat.setZero(m.flat_obs_size());
  }
  // Fills `flat` from the grid and exteroception, following m.flat_obs.
  void flatten(const Morphology& m) {
    for (Index i = 0; i < m.flat_obs_size(); ++i) {
      const FlatObsEntry& e = m.flat_obs[std::size_t(i)];
      flat[i] = e.source == FlatObsEntry::Source::joint ? joints(e.joint, e.feature)
                                                        : extero[e.feature];
    }
  }
};

// What a finished episode reports (undiscounted return and number of steps).
struct EpisodeEnd {
  double episode_return = 0;
  Index length = 0;
};

// The result of one step. `observation` is the observation after the action; when the episode
// ended (terminated or truncated) it is that episode's final observation.
struct Step {
  Observation observation;
  double reward = 0;
  bool terminated = false;  // the task ended (a fall): do not bootstrap
  bool truncated = false;   // cut by a limit: bootstrap from `observation`
  bool diverged = false;    // the simulator blew up; also sets terminated
  bool done() const { return terminated || truncated; }
  EpisodeEnd episode;       // valid when done()
};

}  // namespace odm::env
