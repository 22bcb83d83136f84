// What PPO needs from a policy, and nothing about what the policy is (an MLP, ODM's transformer).
//
// An ActorCritic adds its network to an ad::Graph for a fixed batch of B samples and says
// where the graph's outputs are (PolicyHeads): the Gaussian action mean (B x n_a), its log-std
// (1 x n_a when state-independent, or B x n_a) and the state value (B x 1). Before each forward
// the caller hands it the samples as an ObservationBatch: each sample's context window (its
// copy's last H steps, docs/design/0041) plus the body's Morphology, which says which
// (joint, feature) cell or exteroceptive entry each flat column is, so a per-joint policy (ODM)
// builds its tokens from the same batch an MLP reads directly.
//
//   struct Network { PolicyHeads<S> heads; ... };     // whatever else the policy keeps
//   Network build(ad::Graph<S>& g, Index rows);       // adds statements; call once per graph
//   void set_observations(Network&, const ObservationBatch<S>&);   // before each forward
//   std::vector<nn::NamedParam<S>> parameters();      // what the optimizer updates
//   const env::Morphology& morphology() const;
//   Index context_length() const;                     // optional: H, 1 when absent
//
// Acting (sampling with an explicit RNG, or the mean in deterministic mode) is not the policy's
// job: GaussianActor does it for any ActorCritic. Anything that acts is an Agent.
#pragma once

#include <concepts>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "odm/ad/var.hpp"
#include "odm/env/morphology.hpp"
#include "odm/nn/module.hpp"
#include "odm/rl/gae.hpp"

namespace odm::rl {

// B samples, each a window of its copy's last H steps, oldest first; H = 1 (an MLP) is the
// current observation alone. Rows are sample-major, as attention wants its sequences
// (docs/design/0030): row b H + h is step h of sample b's window, h = H - 1 its current step.
//   flat              (B H) x n_s   observations in the body's flat (Gymnasium) order;
//   previous_actions  (B H) x n_a   row b H + h: the action taken at step h - 1 of the window
//                                   (what the environment executed, within the action bounds);
//                                   zero where step h - 1 is outside the window or the episode
//                                   (h = 0, an episode's first step); empty when H = 1, whose
//                                   window holds no action;
//   valid             B x H         false for steps before the episode start (their rows are
//                                   zero); the current step is always valid.
//   timesteps         B x H         optional: each valid step's index within its episode (0 at
//                                   the episode's first step), what ODM's timestep embedding
//                                   reads and what the pretraining sampler gives it; null where
//                                   the source does not count steps (a policy then counts from
//                                   the window's first valid step).
template <class S>
struct ObservationBatch {
  const env::Morphology& morphology;
  Eigen::Ref<const RowMatrix<S>> flat;
  Eigen::Ref<const RowMatrix<S>> previous_actions;
  Eigen::Ref<const RowMatrix<bool>> valid;
  const RowMatrix<Index>* timesteps = nullptr;
  Index rows() const { return valid.rows(); }     // B
  Index context() const { return valid.cols(); }  // H
};

// Where a policy's outputs live in the graph it was built into.
template <class S>
struct PolicyHeads {
  ad::Var<S> mean;     // B x n_a
  ad::Var<S> log_std;  // 1 x n_a (state-independent) or B x n_a
  ad::Var<S> value;    // B x 1
};

template <class P>
concept ActorCritic =
    requires(P& policy, const P& const_policy, ad::Graph<typename P::Scalar>& graph, Index rows,
             typename P::Network& network,
             const ObservationBatch<typename P::Scalar>& observations) {
      typename P::Scalar;
      typename P::Network;
      { policy.build(graph, rows) } -> std::same_as<typename P::Network>;
      policy.set_observations(network, observations);
      { network.heads } -> std::convertible_to<PolicyHeads<typename P::Scalar>>;
      { policy.parameters() } -> std::same_as<std::vector<nn::NamedParam<typename P::Scalar>>>;
      { const_policy.morphology() } -> std::same_as<const env::Morphology&>;
    };

// Optional: a policy whose training network carries a loss of its own beside PPO's (ODM's
// finetuning adds the pretraining loss on the same windows, docs/design/0066). PPO minimises
// eta_1 L_PPO + eta_2 auxiliary (PpoLossOptions::ppo_weight, auxiliary_weight). Before each forward,
// after set_observations, the trainer hands it the minibatch's executed actions (B x n_a, clipped
// to the bounds: what each window's current step did), the targets a window itself does not hold.
//
//   network.auxiliary                               // 1 x 1, or invalid when not built
//   void set_auxiliary_targets(Network&, const ObservationBatch<S>&, executed actions);
template <class P>
concept HasAuxiliaryLoss =
    ActorCritic<P> &&
    requires(P& policy, typename P::Network& network,
             const ObservationBatch<typename P::Scalar>& observations,
             const RowMatrix<typename P::Scalar>& executed) {
      { network.auxiliary } -> std::convertible_to<ad::Var<typename P::Scalar>>;
      policy.set_auxiliary_targets(network, observations, executed);
    };

// Optional: a policy that acts through a network of its own instead of its training network
// (ODM: forward only, caching each copy's encoded steps, docs/design/0058). GaussianActor uses
// it when present. parameters_changed() tells it that what it cached is stale.
//
//   struct Acting { const PolicyHeads<S>& heads() const;
//                   void forward(const ObservationBatch<S>&); void parameters_changed(); };
//   std::unique_ptr<Acting> build_acting(Index rows) const;
template <class P>
concept HasActingNetwork =
    ActorCritic<P> &&
    requires(const P& policy, Index rows, typename P::Acting& acting,
             const ObservationBatch<typename P::Scalar>& observations) {
      { policy.build_acting(rows) } -> std::same_as<std::unique_ptr<typename P::Acting>>;
      acting.forward(observations);
      acting.parameters_changed();
      { acting.heads() } -> std::convertible_to<const PolicyHeads<typename P::Scalar>&>;
    };

// The context length H a policy declares (its window of past steps); 1 when it declares none.
template <ActorCritic P>
Index context_length(const P& policy) {
  if constexpr (requires { { policy.context_length() } -> std::convertible_to<Index>; }) {
    const Index h = policy.context_length();
    if (h < 1)
      throw ValueError("odm::rl::context_length: policy for body '" + policy.morphology().name +
                       "' declares a context of " + std::to_string(h) + " steps; needs >= 1");
    return h;
  } else {
    return 1;
  }
}

// Anything that chooses actions for a batch of observations (B x n_s in, B x n_a out): a
// GaussianActor over an ActorCritic, or the RandomPolicy baseline. Actions are returned as the
// policy produced them; the caller clips them to the action bounds before stepping.
template <class A>
concept Agent = requires(A& agent, const RowMatrix<double>& observations, std::mt19937_64& rng,
                         bool deterministic, RowMatrix<double>& actions) {
  agent.act(observations, rng, deterministic, actions);
};

// Clips each action column to the body's bounds (in place). Rollouts store the unclipped
// actions and step the environment with the clipped ones, as SB3 does.
template <class D>
void clip_to_bounds(const env::Morphology& m, Eigen::MatrixBase<D>& actions) {
  for (Index j = 0; j < actions.cols(); ++j)
    actions.col(j) = actions.col(j).cwiseMax(m.action_low[j]).cwiseMin(m.action_high[j]);
}

}  // namespace odm::rl
