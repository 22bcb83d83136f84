// GaussianActor: acts with any ActorCritic for a fixed batch of B samples (the N copies of a
// vector env), through one network built once (the policy's acting network when it has one,
// else its training network): one forward for the whole batch, then
//   stochastic:     a = mean + exp(log_std) * eps,  eps ~ N(0, 1) drawn from the caller's RNG
//   deterministic:  a = mean
// It also reports what a rollout stores: the mean, the log-std, V(s) and log pi(a | s).
// Each sample is a context window of the policy's H steps (policy.hpp); act() and the one-step
// forward serve H = 1, where the window is the observation. Nothing allocates after construction.
#pragma once

#include <cmath>
#include <numbers>
#include <random>
#include <span>
#include <string>
#include <vector>

#include "odm/ad/graph.hpp"
#include "odm/rl/policy.hpp"

namespace odm::rl {

namespace detail {
// Where a GaussianActor's forward runs: the policy's own acting network when it has one
// (HasActingNetwork), else its training network built for the batch in a graph of the actor's.
template <ActorCritic P, bool Own = HasActingNetwork<P>>
struct ActingPath {
  using S = typename P::Scalar;
  ActingPath(P& policy, Index batch) : net(policy.build(graph, batch)) {}
  void forward(P& policy, const ObservationBatch<S>& windows) {
    policy.set_observations(net, windows);
    graph.forward();
  }
  const PolicyHeads<S>& heads() const { return net.heads; }
  void parameters_changed() {}  // nothing cached
  ad::Graph<S> graph;
  typename P::Network net;
};
template <ActorCritic P>
struct ActingPath<P, true> {
  using S = typename P::Scalar;
  ActingPath(P& policy, Index batch) : acting(policy.build_acting(batch)) {}
  void forward(P&, const ObservationBatch<S>& windows) { acting->forward(windows); }
  const PolicyHeads<S>& heads() const { return acting->heads(); }
  void parameters_changed() { acting->parameters_changed(); }
  std::unique_ptr<typename P::Acting> acting;
};
}  // namespace detail

template <ActorCritic P>
class GaussianActor {
 public:
  using S = typename P::Scalar;

  GaussianActor(P& policy, Index batch)
      : policy_(policy), context_(context_length(policy)), path_(policy, batch),
        observations_(batch, obs_size()), no_actions_(0, action_size()),
        one_step_(RowMatrix<bool>::Constant(batch, 1, true)), actions_(batch, action_size()),
        log_probs_(batch) {
    const PolicyHeads<S>& h = path_.heads();
    if (h.mean.rows() != batch || h.mean.cols() != action_size() || h.value.rows() != batch ||
        h.value.cols() != 1 || h.log_std.cols() != action_size() ||
        (h.log_std.rows() != 1 && h.log_std.rows() != batch))
      throw ShapeError("odm::rl::GaussianActor: the policy's heads do not fit a batch of " +
                       std::to_string(batch) + " for body '" + policy.morphology().name + "'");
  }

  Index batch() const { return observations_.rows(); }
  Index context() const { return context_; }
  Index obs_size() const { return policy_.morphology().flat_obs_size(); }
  Index action_size() const { return policy_.morphology().flat_action_size(); }

  // Runs the network on B windows (policy scalar); the heads are then readable.
  void forward(const ObservationBatch<S>& windows) {
    const Index B = batch(), H = context_;
    if (windows.rows() != B || windows.context() != H || windows.flat.rows() != B * H ||
        windows.flat.cols() != obs_size() || windows.previous_actions.cols() != action_size() ||
        windows.previous_actions.rows() != (H > 1 ? B * H : 0))
      throw ShapeError("odm::rl::GaussianActor: windows of " +
                       shape_string(windows.rows(), windows.context()) + " (observations " +
                       shape_string(windows.flat.rows(), windows.flat.cols()) +
                       ", previous actions " +
                       shape_string(windows.previous_actions.rows(),
                                    windows.previous_actions.cols()) +
                       "), expected " + shape_string(B, H) + " for body '" +
                       policy_.morphology().name + "'");
    path_.forward(policy_, windows);
  }
  // The policy's parameters changed (an optimizer step, a checkpoint load): an acting network
  // that caches anything computed from them must recompute it at the next forward.
  void parameters_changed() { path_.parameters_changed(); }
  // The same for a policy of context 1: B observations are its windows.
  void forward(const Eigen::Ref<const RowMatrix<S>>& observations) {
    require_one_step("forward(observations)");
    if (observations.rows() != batch() || observations.cols() != obs_size())
      throw ShapeError("odm::rl::GaussianActor: observations are " +
                       shape_string(observations.rows(), observations.cols()) + ", expected " +
                       shape_string(batch(), obs_size()));
    forward(ObservationBatch<S>{policy_.morphology(), observations, no_actions_, one_step_});
  }

  // Fills actions (B x n_a) from the last forward and log pi(a | s) of each row.
  void sample(std::mt19937_64& rng, bool deterministic, Eigen::Ref<RowMatrix<S>> actions,
              std::span<double> log_probs) {
    sample(rng, deterministic, actions, log_probs, 0, batch());
  }
  // Rows [begin, end) only, from this rng (data-parallel shards draw from their own streams).
  void sample(std::mt19937_64& rng, bool deterministic, Eigen::Ref<RowMatrix<S>> actions,
              std::span<double> log_probs, Index begin, Index end) {
    const auto mean = path_.heads().mean.value();
    const auto ls = path_.heads().log_std.value();
    const double half_log_2pi = 0.5 * std::log(2 * std::numbers::pi);
    normal_.reset();  // no cached draw: the actions are a function of the rng's state alone
    for (Index i = begin; i < end; ++i) {
      const Index li = ls.rows() == 1 ? 0 : i;
      double lp = 0;
      for (Index j = 0; j < action_size(); ++j) {
        const double s = double(ls(li, j));
        const S a = deterministic ? mean(i, j) : S(double(mean(i, j)) + std::exp(s) * normal_(rng));
        actions(i, j) = a;
        const double z = (double(a) - double(mean(i, j))) * std::exp(-s);
        lp += -0.5 * z * z - s - half_log_2pi;
      }
      log_probs[std::size_t(i)] = lp;
    }
  }

  // Agent interface: observations from the environment (double), actions back as double.
  // Policies of context 1 only: act() sees no episode boundaries to build windows from.
  void act(const RowMatrix<double>& observations, std::mt19937_64& rng, bool deterministic,
           RowMatrix<double>& actions) {
    require_one_step("act");
    if (observations.rows() != batch() || observations.cols() != obs_size())
      throw ShapeError("odm::rl::GaussianActor::act: observations are " +
                       shape_string(observations.rows(), observations.cols()) + ", expected " +
                       shape_string(batch(), obs_size()));
    observations_ = observations.template cast<S>();
    forward(observations_);
    sample(rng, deterministic, actions_, log_probs_);
    actions = actions_.template cast<double>();
  }

  // The heads of the last forward.
  auto mean() const { return path_.heads().mean.value(); }
  auto log_std() const { return path_.heads().log_std.value(); }  // 1 or B rows
  auto value() const { return path_.heads().value.value(); }      // B x 1
  std::span<const double> log_probs() const { return {log_probs_.data(), log_probs_.size()}; }

 private:
  void require_one_step(const char* what) const {
    if (context_ != 1)
      throw UsageError(std::string("odm::rl::GaussianActor::") + what + ": the policy for body '" +
                       policy_.morphology().name + "' reads windows of " +
                       std::to_string(context_) + " steps; pass an ObservationBatch of windows "
                       "(RolloutBuffer::fill_window) to forward()");
  }

  P& policy_;
  Index context_;
  detail::ActingPath<P> path_;
  RowMatrix<S> observations_, no_actions_;
  RowMatrix<bool> one_step_;
  RowMatrix<S> actions_;
  std::vector<double> log_probs_;
  std::normal_distribution<double> normal_{0.0, 1.0};
};

}  // namespace odm::rl
