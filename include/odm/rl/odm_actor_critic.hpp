// OdmActorCritic: the ODM model (model/odm_model.hpp) as an rl::ActorCritic, so PPO, its
// rollouts and its checkpoints drive it with no special case (docs/design/0046).
//
// It declares context_length() = the model's T_w, so the rollout buffer hands it each copy's last
// T_w steps (docs/design/0041): the per-copy rolling context, reset at every episode start (steps
// before it are invalid), carried across rollouts and saved in PPO's state for exact resume. One
// batched forward acts for all N copies. set_observations scatters the flat (Gymnasium-order)
// observations and previous actions into the model's K x n and K x m grids through the body's
// Morphology, and the heads gather the grid back to the flat action order with a 0/1 selection
// matrix, so the mean and log-std are the body's n_a actions.
//
// Finetuning (docs/design/0066): with_pretraining_loss(weights) makes the training network carry
// the pretraining loss (pretrain/pretrain_loss.hpp) on the same windows as its auxiliary loss, so
// PPO minimises eta_1 L_PPO + eta_2 L_pretrain. The network is then built with heads on every
// step (the state prediction needs them) and the PPO heads read its last step: the same numbers
// as the last-step network. Targets: window step h's action is step h + 1's previous action, the
// current step's is the executed action PPO hands over; states are the window's own.
//
// The timestep a step gets follows the model's timestep origin (model/config.hpp, docs/design/
// 0071), as pretraining gave it: `episode`, its step within the episode where the windows carry it
// (rollouts and WindowedActor do: docs/design/0066), else its index since the window's first
// valid step; `window`, always that index.
#pragma once

#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "odm/ad/ops/matmul.hpp"
#include "odm/model/acting_network.hpp"
#include "odm/model/odm_model.hpp"
#include "odm/pretrain/pretrain_loss.hpp"
#include "odm/rl/policy.hpp"

namespace odm::rl {

template <class S, Index Heads = 2>
class OdmActorCritic {
 public:
  using Scalar = S;
  struct Network {
    PolicyHeads<S> heads;
    model::OdmNetwork<S> model;
    // Staging for the model's batch, sized once at build.
    RowMatrix<S> observations, exteroception, previous_actions;
    RowMatrix<bool> valid;
    RowMatrix<Index> timesteps;
    // With the pretraining loss only (else invalid / empty).
    std::optional<pretrain::PretrainLoss<S>> pretraining;
    ad::Var<S> auxiliary;          // pretraining->total
    RowMatrix<S> action_targets;   // (B T) x K m
  };

  // The model must outlive the policy; `family` names the body's modules (bodies.<family>.*).
  OdmActorCritic(model::OdmModel<S, Heads>& model, std::string family, env::Morphology morphology)
      : model_(&model), family_(std::move(family)), morphology_(std::move(morphology)) {
    morphology_.validate();
    model_->body(family_);  // a family the model has no modules for is an error here, by name
  }

  // The training network carries the pretraining loss from now on (call before building).
  void with_pretraining_loss(pretrain::LossWeights weights) {
    weights.validate();
    pretraining_ = weights;
  }
  const std::optional<pretrain::LossWeights>& pretraining_loss() const { return pretraining_; }

  Index context_length() const { return model_->window(); }
  const env::Morphology& morphology() const { return morphology_; }
  const std::string& family() const { return family_; }
  model::OdmModel<S, Heads>& model() { return *model_; }

  Network build(ad::Graph<S>& g, Index rows) const {
    Network n;
    const Index T = context_length(), K = morphology_.joints;
    n.model = model_->build(g, family_, morphology_, rows, T,
                            pretraining_ ? model::HeadRows::all_steps : model::HeadRows::last_step);
    auto select = g.input(K * morphology_.act_per_joint, morphology_.flat_action_size(),
                          ad::GradMode::none, "flat_action_selection");
    select.value() = selection();
    ad::Var<S> mean_grid = n.model.action_mean, value = n.model.value;
    if (pretraining_) {  // the PPO heads: each window's last step
      ad::Indices last = g.indices(rows);
      for (Index b = 0; b < rows; ++b) last.mutable_data()[b] = b * T + T - 1;
      mean_grid = g.let(ad::gather_rows(n.model.action_mean, last));
      value = g.let(ad::gather_rows(n.model.value, last));
      n.pretraining.emplace(g, n.model, model_->config().layout, *pretraining_);
      n.auxiliary = n.pretraining->total;
      n.action_targets.setZero(rows * T, K * morphology_.act_per_joint);
    }
    n.heads.mean = g.let(ad::matmul(mean_grid, select), "action_mean");
    n.heads.log_std = g.let(ad::matmul(n.model.log_std, select), "log_std");
    n.heads.value = value;
    n.observations.setZero(rows * T * K, morphology_.obs_per_joint);
    n.exteroception.setZero(rows * T, morphology_.extero);
    n.previous_actions.setZero(rows * T * K, morphology_.act_per_joint);
    n.valid.setConstant(rows, T, true);
    n.timesteps.setZero(rows, T);
    return n;
  }

  void set_observations(Network& n, const ObservationBatch<S>& batch) const {
    to_grids(batch, n.model.batch, n.observations, n.exteroception, n.previous_actions, n.valid,
             n.timesteps);
    model_->set_inputs(n.model, {n.observations, n.exteroception, n.previous_actions, n.valid,
                                 n.timesteps});
  }

  // The pretraining loss's targets for the windows set_observations just staged (HasAuxiliaryLoss):
  // executed is B x n_a, each window's current action as the environment executed it.
  void set_auxiliary_targets(Network& n, const ObservationBatch<S>& batch,
                             const RowMatrix<S>& executed) const {
    if (!n.pretraining) throw UsageError("odm::rl::OdmActorCritic: the network has no pretraining loss");
    const Index B = n.model.batch, T = n.model.window, K = morphology_.joints, m = morphology_.act_per_joint;
    if (executed.rows() != B || executed.cols() != morphology_.flat_action_size() || batch.rows() != B)
      throw ShapeError("odm::rl::OdmActorCritic::set_auxiliary_targets: executed actions are " +
                       shape_string(executed.rows(), executed.cols()) + ", body '" + morphology_.name +
                       "' needs " + shape_string(B, morphology_.flat_action_size()));
    // Row b T + h: a_h. For h < T - 1 that is step h + 1's previous action (zero where step h is
    // not real, which the loss does not keep); the last row is the executed action.
    auto& targets = n.action_targets;
    for (Index b = 0; b < B; ++b) {
      for (Index h = 0; h + 1 < T; ++h)
        for (Index k = 0; k < K; ++k)
          for (Index s = 0; s < m; ++s)
            targets(b * T + h, k * m + s) = n.previous_actions((b * T + h + 1) * K + k, s);
      for (Index i = 0; i < morphology_.flat_action_size(); ++i) {
        const auto [j, s] = morphology_.flat_action[std::size_t(i)];
        targets(b * T + T - 1, j * m + s) = executed(b, i);
      }
    }
    const Eigen::Map<const RowMatrix<S>> states(n.observations.data(), B * T, K * morphology_.obs_per_joint);
    n.pretraining->set_targets(n.model, {targets, states, n.exteroception, n.valid});
  }

  // Acting (rl::GaussianActor uses it): the model's forward-only ActingNetwork, which re-encodes
  // only each copy's newest step when its window moved by one (docs/design/0058), with the
  // same flat heads as build()'s.
  class Acting {
   public:
    Acting(const OdmActorCritic& policy, Index rows)
        : policy_(&policy), net_(*policy.model_, policy.family_, policy.morphology_, rows) {
      const env::Morphology& mo = policy.morphology_;
      const Index T = net_.window(), K = mo.joints;
      ad::Graph<S>& g = net_.heads_graph();
      auto select = g.input(K * mo.act_per_joint, mo.flat_action_size(), ad::GradMode::none,
                            "flat_action_selection");
      select.value() = policy.selection();
      heads_.mean = g.let(ad::matmul(net_.action_mean(), select), "action_mean");
      heads_.log_std = g.let(ad::matmul(net_.log_std(), select), "log_std");
      heads_.value = net_.value();
      observations_.setZero(rows * T * K, mo.obs_per_joint);
      exteroception_.setZero(rows * T, mo.extero);
      previous_actions_.setZero(rows * T * K, mo.act_per_joint);
      valid_.setConstant(rows, T, true);
      timesteps_.setZero(rows, T);
    }
    const PolicyHeads<S>& heads() const { return heads_; }
    void forward(const ObservationBatch<S>& batch) {
      policy_->to_grids(batch, net_.copies(), observations_, exteroception_, previous_actions_,
                        valid_, timesteps_);
      net_.forward({observations_, exteroception_, previous_actions_, valid_, timesteps_});
    }
    void parameters_changed() { net_.parameters_changed(); }
    const model::ActingNetwork<S, Heads>& network() const { return net_; }

   private:
    const OdmActorCritic* policy_;
    model::ActingNetwork<S, Heads> net_;
    PolicyHeads<S> heads_;
    RowMatrix<S> observations_, exteroception_, previous_actions_;
    RowMatrix<bool> valid_;
    RowMatrix<Index> timesteps_;
  };
  std::unique_ptr<Acting> build_acting(Index rows) const {
    return std::make_unique<Acting>(*this, rows);
  }

  // The backbone and this body's modules: what its graphs touch and its optimizer steps.
  std::vector<nn::NamedParam<S>> parameters() { return model_->parameters_for(family_); }
  // The same parameters by the same names, for checkpoints (io::save_checkpoint).
  template <class F>
  void visit(F&& f) {
    model_->visit_backbone(f);
    f("bodies." + family_, model_->body(family_));
  }

 private:
  // Scatters B windows of flat observations and previous actions into the model's grids, with
  // validity and timesteps.
  void to_grids(const ObservationBatch<S>& batch, Index B, RowMatrix<S>& observations,
                RowMatrix<S>& exteroception, RowMatrix<S>& previous_actions,
                RowMatrix<bool>& valid, RowMatrix<Index>& timesteps) const {
    const Index T = context_length(), K = morphology_.joints;
    if (batch.rows() != B || batch.context() != T)
      throw ShapeError("odm::rl::OdmActorCritic: windows are " + shape_string(batch.rows(), batch.context()) +
                       " (samples x steps), the network was built for " + shape_string(B, T));
    if (batch.flat.rows() != B * T || batch.flat.cols() != morphology_.flat_obs_size())
      throw ShapeError("odm::rl::OdmActorCritic: observations are " +
                       shape_string(batch.flat.rows(), batch.flat.cols()) + ", body '" +
                       morphology_.name + "' needs " + shape_string(B * T, morphology_.flat_obs_size()));
    const bool has_actions = batch.previous_actions.rows() > 0;
    if (has_actions && (batch.previous_actions.rows() != B * T ||
                        batch.previous_actions.cols() != morphology_.flat_action_size()))
      throw ShapeError("odm::rl::OdmActorCritic: previous actions are " +
                       shape_string(batch.previous_actions.rows(), batch.previous_actions.cols()) +
                       ", body '" + morphology_.name + "' needs " +
                       shape_string(B * T, morphology_.flat_action_size()));
    for (Index r = 0; r < B * T; ++r) {
      for (Index i = 0; i < morphology_.flat_obs_size(); ++i) {
        const env::FlatObsEntry& e = morphology_.flat_obs[std::size_t(i)];
        if (e.source == env::FlatObsEntry::Source::joint)
          observations(r * K + e.joint, e.feature) = batch.flat(r, i);
        else
          exteroception(r, e.feature) = batch.flat(r, i);
      }
      if (has_actions)
        for (Index i = 0; i < morphology_.flat_action_size(); ++i) {
          const auto [j, s] = morphology_.flat_action[std::size_t(i)];
          previous_actions(r * K + j, s) = batch.previous_actions(r, i);
        }
    }
    const RowMatrix<Index>* steps = batch.timesteps;
    if (steps && (steps->rows() != B || steps->cols() != T))
      throw ShapeError("odm::rl::OdmActorCritic: timesteps are " + shape_string(steps->rows(), steps->cols()) +
                       ", the windows " + shape_string(B, T));
    if (model_->config().timestep_origin == model::TimestepOrigin::window) steps = nullptr;
    for (Index b = 0; b < B; ++b) {
      Index since_start = 0;
      for (Index h = 0; h < T; ++h) {
        valid(b, h) = batch.valid(b, h);
        timesteps(b, h) = !batch.valid(b, h) ? 0 : steps ? (*steps)(b, h) : since_start;
        since_start += batch.valid(b, h) ? 1 : 0;
      }
    }
  }

  // The 0/1 matrix from the K m action grid to the body's flat actions.
  RowMatrix<S> selection() const {
    RowMatrix<S> select = RowMatrix<S>::Zero(morphology_.joints * morphology_.act_per_joint,
                                             morphology_.flat_action_size());
    for (Index i = 0; i < morphology_.flat_action_size(); ++i) {
      const auto [j, s] = morphology_.flat_action[std::size_t(i)];
      select(j * morphology_.act_per_joint + s, i) = S(1);
    }
    return select;
  }

  model::OdmModel<S, Heads>* model_;
  std::string family_;
  env::Morphology morphology_;
  std::optional<pretrain::LossWeights> pretraining_;
};

static_assert(ActorCritic<OdmActorCritic<float>>);
static_assert(HasActingNetwork<OdmActorCritic<float>>);
static_assert(HasAuxiliaryLoss<OdmActorCritic<float>>);

}  // namespace odm::rl
