// PpoMinibatch: one minibatch size's graph for the PPO update: the policy's network for B
// windows, the PPO loss on its heads, and the windows themselves. gather() copies the rollout
// samples a shuffled order names into the loss inputs and, through RolloutBuffer::fill_window,
// their windows, so the update reads every sample as the rollout acted on it. `objective` is what
// the update minimises: the PPO loss, or eta_1 L_PPO + eta_2 L_aux for a policy with a loss of
// its own (HasAuxiliaryLoss), whose targets gather() sets from the same windows.
#pragma once

#include <cmath>
#include <span>
#include <vector>

#include "odm/ad/graph.hpp"
#include "odm/dist/communicator.hpp"
#include "odm/rl/observation_window.hpp"
#include "odm/rl/policy.hpp"
#include "odm/rl/ppo_loss.hpp"
#include "odm/rl/rollout_buffer.hpp"

namespace odm::rl {

template <ActorCritic P>
struct PpoMinibatch {
  using S = typename P::Scalar;

  PpoMinibatch(P& policy, const env::Morphology& morphology, Index rows,
               const PpoLossOptions& options)
      : net(policy.build(graph, rows)),
        loss(build_ppo_loss<S>(graph, net.heads, options)),
        windows(morphology, rows, context_length(policy)) {
    objective = loss.total;
    bool has_auxiliary = false;
    if constexpr (HasAuxiliaryLoss<P>) has_auxiliary = net.auxiliary.valid();
    if (options.auxiliary_weight > 0 && !has_auxiliary)
      throw ValueError("odm::rl::PpoMinibatch: auxiliary_weight (eta_2) is " +
                       std::to_string(options.auxiliary_weight) + ", but the policy for body '" +
                       morphology.name + "' builds no auxiliary loss");
    if constexpr (HasAuxiliaryLoss<P>) {
      if (has_auxiliary) {
        auxiliary = net.auxiliary;
        executed.setZero(rows, morphology.flat_action_size());
        if (options.auxiliary_weight > 0)
          objective = graph.let(loss.total * S(options.ppo_weight) + net.auxiliary * S(options.auxiliary_weight),
                                "finetune_loss");
      }
    }
    if (objective.slot() != loss.total.slot() || options.ppo_weight == 1.0) return;
    objective = graph.let(loss.total * S(options.ppo_weight), "scaled_ppo_loss");
  }

  Index rows() const { return windows.batch(); }

  // Fills the inputs from samples[0, rows) of the buffer (step-major sample rows), then hands the
  // policy its windows. With normalize_advantage the minibatch's advantages are normalised with
  // torch's unbiased std, as SB3 does.
  void gather(P& policy, const RolloutBuffer<S>& buffer, std::span<const Index> samples,
              bool normalize_advantage) {
    const Index B = rows(), N = buffer.copies();
    auto actions = loss.actions.value();
    auto old_lp = loss.old_log_probs.value();
    auto adv = loss.advantages.value();
    auto ret = loss.returns.value();
    auto old_v = loss.old_values.value();
    auto old_mean = loss.old_means.value();
    auto old_ls = loss.old_log_stds.value();
    for (Index r = 0; r < B; ++r) {
      const Index k = samples[std::size_t(r)];
      buffer.fill_window(k / N, k % N, windows, r);
      actions.row(r) = buffer.actions.row(k);
      old_mean.row(r) = buffer.means.row(k);
      old_ls.row(r) = buffer.log_stds.row(k);
      old_lp(r, 0) = S(buffer.log_probs.data()[k]);
      adv(r, 0) = S(buffer.advantages.data()[k]);
      ret(r, 0) = S(buffer.returns.data()[k]);
      old_v(r, 0) = S(buffer.values.data()[k]);
      if (auxiliary.valid()) executed.row(r) = buffer.executed_action(k);
    }
    if (normalize_advantage && B > 1) {
      const double mean = adv.template cast<double>().mean();
      const double var = (adv.template cast<double>().array() - mean).square().sum() /
                         double(B - 1);
      adv = ((adv.template cast<double>().array() - mean) / (std::sqrt(var) + 1e-8))
                .template cast<S>()
                .matrix();
    }
    policy.set_observations(net, windows.view());
    if constexpr (HasAuxiliaryLoss<P>)
      if (auxiliary.valid()) policy.set_auxiliary_targets(net, windows.view(), executed);
  }

  // Normalises the advantages over the global minibatch of global_rows samples, these rows and
  // every other rank's (torch's unbiased std, as SB3). One process: gather()'s own formula, bit
  // for bit. Several: one collective of every rank's (count, mean, squared deviations), combined
  // in rank order (Chan et al.'s pairwise update), the same on every rank.
  void normalize_advantages(dist::Communicator& comm, Index global_rows) {
    if (global_rows <= 1) return;
    auto adv = loss.advantages.value();
    double mean = 0, squares = 0;
    if (comm.size() == 1) {
      mean = adv.template cast<double>().mean();
      squares = (adv.template cast<double>().array() - mean).square().sum();
    } else {
      const std::size_t R = std::size_t(comm.size()), me = std::size_t(comm.rank());
      moments_.assign(3 * R, 0.0);
      const double local_mean = adv.template cast<double>().mean();
      moments_[3 * me] = double(adv.size());
      moments_[3 * me + 1] = local_mean;
      moments_[3 * me + 2] = (adv.template cast<double>().array() - local_mean).square().sum();
      comm.sum(std::span<double>(moments_));
      double n = 0;
      for (std::size_t r = 0; r < R; ++r) n += moments_[3 * r], mean += moments_[3 * r] * moments_[3 * r + 1];
      mean /= n;
      for (std::size_t r = 0; r < R; ++r) {
        const double d = moments_[3 * r + 1] - mean;
        squares += moments_[3 * r + 2] + moments_[3 * r] * d * d;
      }
    }
    const double var = squares / double(global_rows - 1);
    adv = ((adv.template cast<double>().array() - mean) / (std::sqrt(var) + 1e-8))
              .template cast<S>()
              .matrix();
  }

  ad::Graph<S> graph;
  typename P::Network net;
  PpoLoss<S> loss;
  ObservationWindow<S> windows;
  ad::Var<S> objective;   // 1 x 1: what backward starts from
  ad::Var<S> auxiliary;   // the policy's own loss (1 x 1), invalid when it has none
  RowMatrix<S> executed;  // B x n_a: each window's executed action, for the auxiliary targets

 private:
  std::vector<double> moments_;  // normalize_advantages' collective (several ranks)
};

}  // namespace odm::rl
