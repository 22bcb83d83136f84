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
//
// Many bodies at once (docs/design/0068): constructed with a padded layout's morphology
// (env::MultiBodyEnv) and the bodies' own morphologies, the policy reads each sample's body from
// the token and action flags of its window's current step and hands the model that body's
// morphology in the layout (env::PaddedLayout::body_morphology): its padded tokens are keys of no
// one, its absent cells are zeroed on input and left out of the heads and of the pretraining loss,
// its prompt is its own. The action is all K m slots; a padded slot's mean is 0 and its log-std
// 0 (constants, so its log-probability term cancels in PPO's ratio, as MetaMorph's does).
#pragma once

#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "odm/ad/ops/broadcast.hpp"
#include "odm/ad/ops/elementwise.hpp"
#include "odm/ad/ops/gather.hpp"
#include "odm/ad/ops/matmul.hpp"
#include "odm/env/padded_layout.hpp"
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
    std::vector<Index> sample_body;  // B: each sample's body (index into bodies()), padded layouts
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
    bodies_.push_back(morphology_);
    body_pointers_.push_back(&bodies_.front());
  }

  // Samples of several bodies in one padded layout: `layout` is the vector environment's
  // morphology (env::MultiBodyEnv::morphology()), `bodies` the bodies' own morphologies
  // (MultiBodyEnv::body_morphology). Bodies the flags cannot tell apart must have the same cells
  // (they share one morphology in the layout); otherwise ValueError names them.
  OdmActorCritic(model::OdmModel<S, Heads>& model, std::string family, env::Morphology layout,
                 const std::vector<env::Morphology>& bodies)
      : model_(&model), family_(std::move(family)), morphology_(std::move(layout)) {
    morphology_.validate();
    model_->body(family_);
    padded_ = env::PaddedLayout::of(morphology_);
    if (bodies.empty()) throw ValueError("odm::rl::OdmActorCritic: no bodies given for the padded layout");
    const Index F = morphology_.joints + padded_->flat_action_size();
    for (const env::Morphology& b : bodies) {
      env::Morphology m = padded_->body_morphology(b);
      std::vector<bool> sig(std::size_t(F), false);
      for (Index k = 0; k < m.joints; ++k) sig[std::size_t(k)] = m.obs_mask.row(k).any() || m.act_mask.row(k).any();
      for (const auto& [j, sl] : m.flat_action) sig[std::size_t(m.joints + j * m.act_per_joint + sl)] = true;
      Index same = -1;
      for (std::size_t d = 0; d < signatures_.size(); ++d)
        if (signatures_[d] == sig) same = Index(d);
      if (same >= 0) {
        const env::Morphology& o = bodies_[std::size_t(same)];
        if (o.obs_mask != m.obs_mask || o.act_mask != m.act_mask)
          throw ValueError("odm::rl::OdmActorCritic: bodies '" + o.name + "' and '" + m.name +
                           "' have the same token and action flags but different observation cells; "
                           "the padded observation cannot tell them apart");
        continue;
      }
      signatures_.push_back(std::move(sig));
      bodies_.push_back(std::move(m));
    }
    for (const env::Morphology& m : bodies_) body_pointers_.push_back(&m);
  }
  // Move-only (the body pointers point into bodies_; a move keeps its buffer).
  OdmActorCritic(const OdmActorCritic&) = delete;
  OdmActorCritic& operator=(const OdmActorCritic&) = delete;

  // The morphologies the model reads samples as: the body's own, or each distinct body of a
  // padded layout in it.
  const std::vector<env::Morphology>& bodies() const { return bodies_; }
  bool padded() const { return padded_.has_value(); }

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
    n.model = model_->build(g, family_, body_pointers_, rows, T,
                            pretraining_ ? model::HeadRows::all_steps : model::HeadRows::last_step);
    auto select = g.input(K * morphology_.act_per_joint, morphology_.flat_action_size(),
                          ad::GradMode::none, "flat_action_selection");
    select.value() = selection();
    ad::Var<S> mean_grid = n.model.action_mean, value = n.model.value, cells = n.model.action_cells;
    if (pretraining_) {  // the PPO heads: each window's last step
      ad::Indices last = g.indices(rows);
      for (Index b = 0; b < rows; ++b) last.mutable_data()[b] = b * T + T - 1;
      mean_grid = g.let(ad::gather_rows(n.model.action_mean, last));
      value = g.let(ad::gather_rows(n.model.value, last));
      if (cells.rows() > 1) cells = g.let(ad::gather_rows(n.model.action_cells, last));
      n.pretraining.emplace(g, n.model, model_->config().layout, *pretraining_);
      n.auxiliary = n.pretraining->total;
      n.action_targets.setZero(rows * T, K * morphology_.act_per_joint);
    }
    n.heads.mean = g.let(ad::matmul(mean_grid, select), "action_mean");
    n.heads.log_std = padded_ ? padded_log_std(g, n.model.log_std, select, cells)
                              : g.let(ad::matmul(n.model.log_std, select), "log_std");
    n.heads.value = value;
    n.observations.setZero(rows * T * K, morphology_.obs_per_joint);
    n.exteroception.setZero(rows * T, network_extero());
    n.sample_body.assign(std::size_t(rows), 0);
    n.previous_actions.setZero(rows * T * K, morphology_.act_per_joint);
    n.valid.setConstant(rows, T, true);
    n.timesteps.setZero(rows, T);
    return n;
  }

  void set_observations(Network& n, const ObservationBatch<S>& batch) const {
    to_grids(batch, n.model.batch, n.observations, n.exteroception, n.previous_actions, n.valid,
             n.timesteps, n.sample_body.data());
    model_->set_inputs(n.model, {n.observations, n.exteroception, n.previous_actions, n.valid,
                                 n.timesteps, n.sample_body.data()});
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
        : policy_(&policy), net_(*policy.model_, policy.family_, policy.bodies_, rows) {
      const env::Morphology& mo = policy.morphology_;
      const Index T = net_.window(), K = mo.joints;
      ad::Graph<S>& g = net_.heads_graph();
      auto select = g.input(K * mo.act_per_joint, mo.flat_action_size(), ad::GradMode::none,
                            "flat_action_selection");
      select.value() = policy.selection();
      heads_.mean = g.let(ad::matmul(net_.action_mean(), select), "action_mean");
      heads_.log_std = policy.padded_ ? policy.padded_log_std(g, net_.log_std(), select, net_.action_cells())
                                      : g.let(ad::matmul(net_.log_std(), select), "log_std");
      heads_.value = net_.value();
      observations_.setZero(rows * T * K, mo.obs_per_joint);
      exteroception_.setZero(rows * T, policy.network_extero());
      sample_body_.assign(std::size_t(rows), 0);
      previous_actions_.setZero(rows * T * K, mo.act_per_joint);
      valid_.setConstant(rows, T, true);
      timesteps_.setZero(rows, T);
    }
    const PolicyHeads<S>& heads() const { return heads_; }
    void forward(const ObservationBatch<S>& batch) {
      policy_->to_grids(batch, net_.copies(), observations_, exteroception_, previous_actions_,
                        valid_, timesteps_, sample_body_.data());
      net_.forward({observations_, exteroception_, previous_actions_, valid_, timesteps_,
                    sample_body_.data()});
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
    std::vector<Index> sample_body_;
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
                RowMatrix<bool>& valid, RowMatrix<Index>& timesteps, Index* sample_body) const {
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
    const Index x = network_extero();  // a padded layout's flags are no exteroception
    for (Index r = 0; r < B * T; ++r) {
      for (Index i = 0; i < morphology_.flat_obs_size(); ++i) {
        const env::FlatObsEntry& e = morphology_.flat_obs[std::size_t(i)];
        if (e.source == env::FlatObsEntry::Source::joint)
          observations(r * K + e.joint, e.feature) = batch.flat(r, i);
        else if (e.feature < x)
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
    for (Index b = 0; b < B; ++b) sample_body[b] = padded_ ? body_of(batch, b * T + T - 1, b) : 0;
    for (Index b = 0; b < B; ++b) {
      Index since_start = 0;
      for (Index h = 0; h < T; ++h) {
        valid(b, h) = batch.valid(b, h);
        timesteps(b, h) = !batch.valid(b, h) ? 0 : steps ? (*steps)(b, h) : since_start;
        since_start += batch.valid(b, h) ? 1 : 0;
      }
    }
  }

  Index network_extero() const { return padded_ ? padded_->extero : morphology_.extero; }

  // The body whose flags flat observation row r carries (of sample b), among bodies_.
  Index body_of(const ObservationBatch<S>& batch, Index r, Index b) const {
    const Index K = padded_->tokens, tf = padded_->token_flags_begin(), af = padded_->action_flags_begin();
    for (std::size_t d = 0; d < signatures_.size(); ++d) {
      const std::vector<bool>& sig = signatures_[d];
      bool same = true;
      for (Index k = 0; k < K && same; ++k) same = (batch.flat(r, tf + k) > S(0.5)) == sig[std::size_t(k)];
      for (Index s = 0; s < padded_->flat_action_size() && same; ++s)
        same = (batch.flat(r, af + s) > S(0.5)) == sig[std::size_t(K + s)];
      if (same) return Index(d);
    }
    throw ValueError("odm::rl::OdmActorCritic: sample " + std::to_string(b) +
                     "'s token and action flags match none of the policy's " +
                     std::to_string(signatures_.size()) + " bodies");
  }

  // Padded layouts: each sample's log-std, the body's slots the parameter's and padded slots 0.
  ad::Var<S> padded_log_std(ad::Graph<S>& g, const ad::Var<S>& log_std, const ad::Var<S>& select,
                            const ad::Var<S>& cells) const {
    auto flat = g.let(ad::matmul(log_std, select));  // selection is the identity here: K m slots
    if (cells.rows() == 1) return g.let(ad::mul(flat, cells), "log_std");
    return g.let(ad::mul(ad::broadcast_rows(flat, cells.rows()), cells), "log_std");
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
  std::optional<env::PaddedLayout> padded_;
  std::vector<env::Morphology> bodies_;  // what the model reads samples as (one unless padded)
  std::vector<const env::Morphology*> body_pointers_;
  std::vector<std::vector<bool>> signatures_;  // per bodies_ entry: K token then K m slot flags
  std::optional<pretrain::LossWeights> pretraining_;
};

static_assert(ActorCritic<OdmActorCritic<float>>);
static_assert(HasActingNetwork<OdmActorCritic<float>>);
static_assert(HasAuxiliaryLoss<OdmActorCritic<float>>);

}  // namespace odm::rl
