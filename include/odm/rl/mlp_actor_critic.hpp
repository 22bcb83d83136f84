// MlpActorCritic: stable-baselines3's default PPO policy for continuous actions, the paper's
// "PPO" baseline. Separate actor and critic MLPs (64-64, tanh), orthogonal init with gain
// sqrt(2) for hidden layers, 0.01 for the action head and 1 for the value head, biases 0, and a
// state-independent log-std initialised to 0. Parameter names are SB3's state_dict keys
// (mlp_extractor.policy_net.0.weight, action_net.bias, log_std, ...).
#pragma once

#include <cmath>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include "odm/ad/graph.hpp"
#include "odm/ad/ops/linear.hpp"
#include "odm/ad/ops/transcendental.hpp"
#include "odm/nn/init.hpp"
#include "odm/nn/linear.hpp"
#include "odm/rl/policy.hpp"

namespace odm::rl {

template <class S>
class MlpActorCritic {
 public:
  using Scalar = S;
  struct Network {
    PolicyHeads<S> heads;
    ad::Var<S> observations;  // B x n_s input
  };

  explicit MlpActorCritic(env::Morphology morphology, std::vector<Index> hidden = {64, 64})
      : morphology_(std::move(morphology)),
        action_net_(last_width(hidden), morphology_.flat_action_size()),
        value_net_(last_width(hidden), 1),
        log_std_(1, morphology_.flat_action_size(), "log_std") {
    morphology_.validate();
    if (morphology_.flat_obs_size() == 0 || morphology_.flat_action_size() == 0)
      throw ValueError("odm::rl::MlpActorCritic: body '" + morphology_.name +
                       "' has no observations or no actions");
    Index in = morphology_.flat_obs_size();
    policy_net_.reserve(hidden.size());
    value_trunk_.reserve(hidden.size());
    for (Index width : hidden) {
      if (width <= 0) throw ValueError("odm::rl::MlpActorCritic: hidden widths must be positive");
      policy_net_.emplace_back(in, width);
      value_trunk_.emplace_back(in, width);
      in = width;
    }
  }

  // SB3's initialisation; the same rng reproduces the same parameters.
  void reset(std::mt19937_64& rng) {
    auto init = [&](nn::Linear<S>& l, double gain) {
      nn::init::orthogonal(l.weight, gain, rng);
      nn::init::constant(l.bias, 0.0);
    };
    for (auto& l : policy_net_) init(l, std::sqrt(2.0));
    for (auto& l : value_trunk_) init(l, std::sqrt(2.0));
    init(action_net_, 0.01);
    init(value_net_, 1.0);
    nn::init::constant(log_std_, 0.0);
  }

  Network build(ad::Graph<S>& g, Index rows) const {
    Network net;
    net.observations = g.input(rows, morphology_.flat_obs_size(), ad::GradMode::none, "observations");
    ad::Var<S> h = net.observations;
    for (const auto& l : policy_net_) h = g.let(ad::tanh(l(h)));
    net.heads.mean = g.let(action_net_(h), "action_mean");
    h = net.observations;
    for (const auto& l : value_trunk_) h = g.let(ad::tanh(l(h)));
    net.heads.value = g.let(value_net_(h), "value");
    net.heads.log_std = log_std_.var();
    return net;
  }

  void set_observations(Network& net, const ObservationBatch<S>& batch) const {
    net.observations.assign(batch.flat);
  }

  template <class F>
  void visit(F&& f) {
    for (std::size_t k = 0; k < policy_net_.size(); ++k)  // SB3 counts the Tanh modules too
      f("mlp_extractor.policy_net." + std::to_string(2 * k), policy_net_[k]);
    for (std::size_t k = 0; k < value_trunk_.size(); ++k)
      f("mlp_extractor.value_net." + std::to_string(2 * k), value_trunk_[k]);
    f("action_net", action_net_);
    f("value_net", value_net_);
    f("log_std", log_std_);
  }
  std::vector<nn::NamedParam<S>> parameters() { return nn::parameters<S>(*this); }
  const env::Morphology& morphology() const { return morphology_; }
  Index context_length() const { return 1; }  // the current observation alone
  const ad::Param<S>& log_std() const { return log_std_; }

 private:
  static Index last_width(const std::vector<Index>& hidden) {
    if (hidden.empty()) throw ValueError("odm::rl::MlpActorCritic: needs at least one hidden layer");
    return hidden.back();
  }
  env::Morphology morphology_;
  std::vector<nn::Linear<S>> policy_net_, value_trunk_;
  nn::Linear<S> action_net_, value_net_;
  ad::Param<S> log_std_;
};

static_assert(ActorCritic<MlpActorCritic<float>>);

}  // namespace odm::rl
