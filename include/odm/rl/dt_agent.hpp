// DtAgent: a Decision Transformer acting online, conditioned on a target return, as the DT code's
// evaluate_episode_rtg does it: the first step's return-to-go is target x scale, each reward seen
// lowers it by reward x scale, the states are normalised with the training data's mean and std,
// and the model sees the last K steps (left-padded at the episode's start) with a zero action in
// the current step's slot (the causal mask hides it from the state token that predicts it).
//
// An Agent for rl::evaluate, which tells it the rewards after each step (observe_rewards), when a
// copy's episode ends (episode_ended) and when all copies reset (reset_context). N copies act in
// one batched forward-only graph. The policy is deterministic: the tanh head's output is the
// action. Nothing allocates after construction.
#pragma once

#include <algorithm>
#include <cmath>
#include <random>
#include <string>
#include <vector>

#include "odm/core/eigen.hpp"
#include "odm/env/morphology.hpp"
#include "odm/model/decision_transformer.hpp"

namespace odm::rl {

template <class S>
class DtAgent {
 public:
  // obs_mean, obs_std: the training data's statistics (std 0: the entry is left unscaled, as the
  // window sampler does).
  DtAgent(const model::DecisionTransformer<S>& model, const env::Morphology& body, const Eigen::VectorXd& obs_mean,
          const Eigen::VectorXd& obs_std, double target_return, double return_scale, Index copies)
      : body_(body),
        graph_(model, copies, model::DtGraphMode::acting),
        mean_(obs_mean),
        inv_std_(obs_std.unaryExpr([](double v) { return v > 0 ? 1.0 / v : 1.0; })),
        target_(target_return),
        scale_(return_scale),
        last_timestep_(model.config().max_timestep - 1),
        age_(std::size_t(copies), -1),
        t_(std::size_t(copies), 0),
        rtg_(std::size_t(copies), 0.0) {
    const std::string op = "odm::rl::DtAgent: ";
    if (!std::isfinite(target_return))
      throw ValueError(op + "the target return is " + std::to_string(target_return) + "; it must be a finite number");
    if (!(return_scale > 0) || !std::isfinite(return_scale))
      throw ValueError(op + "return_scale is " + std::to_string(return_scale) + ", must be positive and finite");
    const model::DtConfig& c = model.config();
    if (body.flat_obs_size() != c.state_dim || body.flat_action_size() != c.act_dim)
      throw ValueError(op + "body '" + body.name + "' has n_s, n_a = " + std::to_string(body.flat_obs_size()) + ", " +
                       std::to_string(body.flat_action_size()) + "; the model was trained for " +
                       std::to_string(c.state_dim) + ", " + std::to_string(c.act_dim));
    if (obs_mean.size() != c.state_dim || obs_std.size() != c.state_dim)
      throw ValueError(op + "the observation statistics have " + std::to_string(obs_mean.size()) + " and " +
                       std::to_string(obs_std.size()) + " entries; the model has " + std::to_string(c.state_dim) +
                       " states");
    graph_.states.value().setZero();
    graph_.actions.value().setZero();
    graph_.returns_to_go.value().setZero();
    graph_.timesteps.values().setZero();
  }

  Index copies() const { return graph_.batch(); }
  double target_return() const { return target_; }
  void reset_context() { std::fill(age_.begin(), age_.end(), Index(-1)); }
  void episode_ended(Index i) {
    if (i < 0 || i >= copies())
      throw ValueError("odm::rl::DtAgent::episode_ended: copy " + std::to_string(i) + " of " + std::to_string(copies()));
    age_[std::size_t(i)] = -1;
  }
  // The rewards of the step just taken, one per copy: each lowers its copy's return-to-go.
  void observe_rewards(const Eigen::VectorXd& rewards) {
    if (rewards.size() != copies())
      throw ValueError("odm::rl::DtAgent::observe_rewards: " + std::to_string(rewards.size()) + " rewards for " +
                       std::to_string(copies()) + " copies");
    for (Index i = 0; i < copies(); ++i) rtg_[std::size_t(i)] -= rewards[i] * scale_;
  }

  void act(const RowMatrix<double>& observations, std::mt19937_64&, bool, RowMatrix<double>& actions) {
    const Index N = copies(), K = graph_.context(), ns = body_.flat_obs_size(), na = body_.flat_action_size();
    if (observations.rows() != N || observations.cols() != ns)
      throw ShapeError("odm::rl::DtAgent::act: observations are " + shape_string(observations.rows(), observations.cols()) +
                       ", expected " + shape_string(N, ns) + " for body '" + body_.name + "'");
    auto st = graph_.states.value();
    auto ac = graph_.actions.value();
    auto rt = graph_.returns_to_go.value();
    Index* ts = graph_.timesteps.mutable_data();
    bool* valid = graph_.valid.mutable_data();
    for (Index i = 0; i < N; ++i) {
      const std::size_t c = std::size_t(i);
      const Index base = i * K;
      if (age_[c] < 0) {
        age_[c] = 0, t_[c] = 0, rtg_[c] = target_ * scale_;
      } else {
        age_[c] = std::min(age_[c] + 1, K - 1), ++t_[c];
        for (Index h = 0; h + 1 < K; ++h) {  // one step towards the past
          st.row(base + h) = st.row(base + h + 1);
          ac.row(base + h) = ac.row(base + h + 1);
          rt(base + h, 0) = rt(base + h + 1, 0);
          ts[base + h] = ts[base + h + 1];
        }
      }
      const Index now = base + K - 1;
      for (Index j = 0; j < ns; ++j) st(now, j) = S((observations(i, j) - mean_[j]) * inv_std_[j]);
      ac.row(now).setZero();
      rt(now, 0) = S(rtg_[c]);
      ts[now] = std::min(t_[c], last_timestep_);
      for (Index h = 0; h < K; ++h) {
        valid[base + h] = K - 1 - h <= age_[c];
        if (!valid[base + h]) st.row(base + h).setZero(), ac.row(base + h).setZero(), rt(base + h, 0) = 0, ts[base + h] = 0;
      }
    }
    graph_.masks_from_valid();
    graph_.g.forward();
    const auto pred = graph_.action_pred.value();
    actions.resize(N, na);
    for (Index i = 0; i < N; ++i)
      for (Index j = 0; j < na; ++j) {
        const double a = double(pred(i * K + K - 1, j));
        actions(i, j) = a;
        ac(i * K + K - 1, j) = S(std::clamp(a, body_.action_low[j], body_.action_high[j]));  // as executed
      }
  }

 private:
  const env::Morphology& body_;
  model::DtGraph<S> graph_;
  Eigen::VectorXd mean_, inv_std_;
  double target_, scale_;
  Index last_timestep_;
  std::vector<Index> age_, t_;  // age: earlier steps in the window (-1: none yet); t: step in the episode
  std::vector<double> rtg_;
};

}  // namespace odm::rl
