// WindowedActor: an Agent for a policy that reads context windows (ODM: H = T_w), for acting
// outside a rollout (rl::evaluate). It keeps each copy's rolling window of its last H
// observations and executed actions, in ObservationBatch's layout (docs/design/0041), and runs
// one batched forward for all N copies a step through a GaussianActor.
//
// A copy's window restarts when its episode ends: the caller says so with episode_ended(i)
// (rl::evaluate does, for any agent that has it) and reset_context() after a reset of all copies.
// Previous actions are recorded clipped to the body's bounds, as the environment executed them.
// Each window step carries its step within the episode (the window's timesteps), as rollouts do.
// Nothing allocates after construction.
#pragma once

#include <algorithm>
#include <random>
#include <string>
#include <vector>

#include "odm/rl/gaussian_actor.hpp"
#include "odm/rl/observation_window.hpp"

namespace odm::rl {

template <ActorCritic P>
class WindowedActor {
 public:
  using S = typename P::Scalar;

  WindowedActor(P& policy, Index copies)
      : morphology_(policy.morphology()),
        actor_(policy, copies),
        window_(morphology_, copies, actor_.context()),
        age_(std::size_t(copies), 0),
        step_(std::size_t(copies), 0),
        last_action_(copies, morphology_.flat_action_size()),
        actions_(copies, morphology_.flat_action_size()),
        log_probs_(std::size_t(copies)) {
    reset_context();
  }

  Index copies() const { return window_.batch(); }
  Index context() const { return window_.context(); }
  // Every copy starts a new episode (after VectorEnv::reset).
  // Also drops what the acting network cached, so parameters changed between evaluations are
  // read afresh.
  void reset_context() {
    std::fill(age_.begin(), age_.end(), Index(-1));
    actor_.parameters_changed();
  }
  // The policy's parameters changed while the copies' episodes go on.
  void parameters_changed() { actor_.parameters_changed(); }
  // Copy i's episode ended on the last step: its next observation starts a new one.
  void episode_ended(Index i) {
    if (i < 0 || i >= copies())
      throw ValueError("odm::rl::WindowedActor::episode_ended: copy " + std::to_string(i) +
                       " of " + std::to_string(copies()));
    age_[std::size_t(i)] = -1;
  }

  // Agent: the N copies' current observations in, actions out (as the policy produced them).
  void act(const RowMatrix<double>& observations, std::mt19937_64& rng, bool deterministic,
           RowMatrix<double>& actions) {
    const Index N = copies(), H = context();
    if (observations.rows() != N || observations.cols() != morphology_.flat_obs_size())
      throw ShapeError("odm::rl::WindowedActor::act: observations are " +
                       shape_string(observations.rows(), observations.cols()) + ", expected " +
                       shape_string(N, morphology_.flat_obs_size()) + " for body '" +
                       morphology_.name + "'");
    for (Index i = 0; i < N; ++i) {
      Index& age = age_[std::size_t(i)];
      const bool continues = age >= 0;
      age = continues ? std::min(age + 1, H - 1) : 0;
      Index& step = step_[std::size_t(i)];
      step = continues ? step + 1 : 0;
      const Index base = i * H;
      for (Index h = 0; h + 1 < H; ++h) {  // shift the window one step towards the past
        window_.flat.row(base + h) = window_.flat.row(base + h + 1);
        window_.previous_actions.row(base + h) = window_.previous_actions.row(base + h + 1);
      }
      window_.flat.row(base + H - 1) = observations.row(i).template cast<S>();
      if (H > 1) {
        if (continues)
          window_.previous_actions.row(base + H - 1) = last_action_.row(i);
        else
          window_.previous_actions.row(base + H - 1).setZero();
      }
      for (Index h = 0; h < H; ++h) {
        const bool valid = H - 1 - h <= age;
        window_.valid(i, h) = valid;
        window_.timesteps(i, h) = valid ? step - (H - 1 - h) : 0;
        if (!valid) {
          window_.flat.row(base + h).setZero();
          if (H > 1) window_.previous_actions.row(base + h).setZero();
        }
      }
      // Step 0's previous action lies before the window: zero, as the rollout's windows have it.
      if (H > 1) window_.previous_actions.row(base).setZero();
    }
    actor_.forward(window_.view());
    actor_.sample(rng, deterministic, actions_, log_probs_);
    actions = actions_.template cast<double>();
    for (Index i = 0; i < N; ++i)  // what the environment executes (evaluate clips likewise)
      for (Index j = 0; j < morphology_.flat_action_size(); ++j)
        last_action_(i, j) = S(std::clamp(double(actions_(i, j)), morphology_.action_low[j],
                                          morphology_.action_high[j]));
  }

  const ObservationWindow<S>& window() const { return window_; }

 private:
  const env::Morphology& morphology_;
  GaussianActor<P> actor_;
  ObservationWindow<S> window_;
  std::vector<Index> age_;  // earlier steps of the copy's episode in its window; -1: none yet
  std::vector<Index> step_;  // the copy's current step within its episode
  RowMatrix<S> last_action_, actions_;
  std::vector<double> log_probs_;
};

}  // namespace odm::rl
