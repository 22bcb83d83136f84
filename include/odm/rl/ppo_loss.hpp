// The PPO loss on top of any policy's heads, as statements of the policy's graph.
//
//   ratio      = exp(log pi(a|s) - log pi_old(a|s))
//   surrogate  = mean(min(ratio A, clamp(ratio, 1 - eps, 1 + eps) A))            (to maximise)
//   actor      = surrogate - beta * mean(KL(pi_old || pi))                        (paper's L^Actor)
//   critic     = mean((V - R)^2), or with value clipping c
//                mean(max((V - R)^2, (V_old + clamp(V - V_old, -c, c) - R)^2))     (L^Critic)
//   total      = eta_A * actor + eta_C * critic - c_ent * mean(entropy)           (minimised)
//
// The paper's table gives eta_A = -1, eta_C = 0.1; its formula L = -eta_A L^Actor + eta_C L^Critic
// would then minimise the surrogate, so the sign is read as "eta_A multiplies the objective"
// (docs/design/0027). SB3's loss is eta_A = -1, eta_C = vf_coef, beta = 0.
// A = advantages (normalised by the caller if wanted), R = returns, V_old and the old mean and
// log-std are what the rollout recorded; all are inputs the caller fills before each forward.
#pragma once

#include <cmath>
#include <string>

#include "odm/ad/graph.hpp"
#include "odm/ad/ops/elementwise.hpp"
#include "odm/ad/ops/gaussian.hpp"
#include "odm/ad/ops/mse.hpp"
#include "odm/ad/ops/reduce.hpp"
#include "odm/ad/ops/transcendental.hpp"
#include "odm/rl/policy.hpp"

namespace odm::rl {

struct PpoLossOptions {
  double clip = 0.2;          // epsilon: the ratio's trust region
  double clip_value = 0.0;    // c: clip V around V_old; 0 turns value clipping off
  double kl_coef = 0.0;       // beta: KL(old || new) penalty; 0 builds no KL term
  double actor_coef = -1.0;   // eta_A (negative: the surrogate is maximised)
  double critic_coef = 0.5;   // eta_C
  double entropy_coef = 0.0;  // bonus for entropy
  // What the update minimises: ppo_weight * total + auxiliary_weight * the policy's own loss
  // (HasAuxiliaryLoss: ODM finetuning's L_ft = eta_1 L_PPO + eta_2 L_pretrain, docs/design/0066).
  // 1 and 0 (the default) minimise total itself, the same node as before.
  double ppo_weight = 1.0;        // eta_1
  double auxiliary_weight = 0.0;  // eta_2

  void validate() const {
    auto bad = [](const std::string& what) {
      throw ValueError("odm::rl::PpoLossOptions: " + what);
    };
    if (!(clip > 0 && clip < 1)) bad("clip must lie in (0, 1), got " + std::to_string(clip));
    if (!(clip_value >= 0)) bad("clip_value must be >= 0 (0: off), got " + std::to_string(clip_value));
    for (double c : {kl_coef, actor_coef, critic_coef, entropy_coef})
      if (!std::isfinite(c)) bad("coefficients must be finite");
    if (!(ppo_weight >= 0 && std::isfinite(ppo_weight)))
      bad("ppo_weight (eta_1) must be finite and >= 0, got " + std::to_string(ppo_weight));
    if (!(auxiliary_weight >= 0 && std::isfinite(auxiliary_weight)))
      bad("auxiliary_weight (eta_2) must be finite and >= 0, got " + std::to_string(auxiliary_weight));
  }
};

template <class S>
struct PpoLoss {
  // Inputs, B rows each: fill before every forward.
  ad::Var<S> actions;        // B x n_a, the sampled (unclipped) actions
  ad::Var<S> old_log_probs;  // B x 1
  ad::Var<S> advantages;     // B x 1
  ad::Var<S> returns;        // B x 1
  ad::Var<S> old_values;     // B x 1 (read only with value clipping)
  ad::Var<S> old_means;      // B x n_a (read only with a KL penalty)
  ad::Var<S> old_log_stds;   // B x n_a (read only with a KL penalty)
  // Outputs.
  ad::Var<S> log_probs;   // B x 1
  ad::Var<S> ratio;       // B x 1
  ad::Var<S> surrogate;   // 1 x 1
  ad::Var<S> kl;          // 1 x 1, empty when kl_coef == 0
  ad::Var<S> value_loss;  // 1 x 1
  ad::Var<S> entropy;     // 1 x 1, mean over samples of the summed per-dimension entropy
  ad::Var<S> total;       // 1 x 1: backward from this

  // Diagnostics from the last forward, as SB3 logs them.
  double clip_fraction(double clip) const {
    const auto r = ratio.value().array();
    return double(((r - S(1)).abs() > S(clip)).count()) / double(r.size());
  }
  double approx_kl() const {  // mean((r - 1) - log r), Schulman's low-variance estimator
    const auto r = ratio.value().array().template cast<double>();
    return ((r - 1.0) - r.log()).mean();
  }
};

// Adds the loss to the graph the heads were built into.
template <class S>
PpoLoss<S> build_ppo_loss(ad::Graph<S>& g, const PolicyHeads<S>& heads, const PpoLossOptions& o) {
  using namespace ad;
  o.validate();
  const Index B = heads.mean.rows(), A = heads.mean.cols();
  if (heads.value.rows() != B || heads.value.cols() != 1)
    throw ShapeError("odm::rl::build_ppo_loss: value head is " +
                     shape_string(heads.value.rows(), heads.value.cols()) + ", expected " +
                     shape_string(B, 1));
  PpoLoss<S> l;
  l.actions = g.input(B, A, GradMode::none, "actions");
  l.old_log_probs = g.input(B, 1, GradMode::none, "old_log_probs");
  l.advantages = g.input(B, 1, GradMode::none, "advantages");
  l.returns = g.input(B, 1, GradMode::none, "returns");
  l.old_values = g.input(B, 1, GradMode::none, "old_values");
  l.old_means = g.input(B, A, GradMode::none, "old_means");
  l.old_log_stds = g.input(B, A, GradMode::none, "old_log_stds");

  l.log_probs = g.let(gaussian_log_prob(heads.mean, heads.log_std, l.actions), "log_probs");
  l.ratio = g.let(exp(l.log_probs - l.old_log_probs), "ratio");
  const S lo = S(1 - o.clip), hi = S(1 + o.clip);
  l.surrogate = g.let(mean(min(mul(l.ratio, l.advantages),
                               mul(clamp(l.ratio, lo, hi), l.advantages))), "surrogate");
  if (o.clip_value > 0) {
    const S c = S(o.clip_value);
    l.value_loss = g.let(mean(max(square(heads.value - l.returns),
                                  square(l.old_values + clamp(heads.value - l.old_values, -c, c) -
                                         l.returns))), "value_loss");
  } else {
    l.value_loss = g.let(mse(heads.value, l.returns), "value_loss");
  }
  l.entropy = g.let(mean(gaussian_entropy(heads.log_std)), "entropy");
  const S ea = S(o.actor_coef), ec = S(o.critic_coef), ent = S(o.entropy_coef);
  if (o.kl_coef != 0) {
    l.kl = g.let(mean(gaussian_kl(l.old_means, l.old_log_stds, heads.mean, heads.log_std)), "kl");
    l.total = g.let(ea * (l.surrogate - S(o.kl_coef) * l.kl) + ec * l.value_loss - ent * l.entropy,
                    "ppo_loss");
  } else {
    l.total = g.let(ea * l.surrogate + ec * l.value_loss - ent * l.entropy, "ppo_loss");
  }
  return l;
}

}  // namespace odm::rl
