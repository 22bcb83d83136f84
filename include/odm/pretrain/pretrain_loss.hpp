// PretrainLoss: the paper's pretraining loss on one body's network (training paradigm, eq. 7),
// each sample's cells its own morphology's where the network serves several,
//
//   L = eta_i MSE(a-hat, a) + eta_p MSE(s-hat, s)
//
// MSE is the mean over the kept cells of the whole batch:
//   imitation   row b T + h: the action a_h of step h, kept where step h is a real step (not
//               padding) and the body has that (joint, slot) cell;
//   prediction  interleaved layout: row h predicts s_h from the history through a_{h-1}, kept where
//               step h - 1 is a real step of the window (so row 0, the paper's "t = 0 is masked
//               out", and the first real step after padding are left out);
//               step-token layout: row h predicts s_{h+1}, kept where h + 1 < T (the window holds
//               no s_T) and step h is real;
//               in both, only the body's present observation cells and its exteroception count.
// Targets come from the same per-joint grids that feed the model (a batch row's K m action grid
// and K n state grid plus x), so they are in the model's units (normalised observations when the
// sampler normalises). eta_p = 0 (--no-prediction) leaves the prediction term out of L (the state
// head's gradient is exactly 0; AdamW's decoupled decay still shrinks it, which no output of the
// policy reads); the prediction MSE is still computed, for validation. set_targets allocates nothing.
#pragma once

#include <string>

#include "odm/ad/ops/elementwise.hpp"
#include "odm/ad/ops/mse.hpp"
#include "odm/model/odm_model.hpp"

namespace odm::pretrain {

// The paper's weights (its hyperparameter table): eta_i 1.0, eta_p 0.1.
struct LossWeights {
  double imitation = 1.0;   // eta_i
  double prediction = 0.1;  // eta_p
  void validate() const {
    if (!(imitation >= 0) || !(prediction >= 0) || !std::isfinite(imitation) ||
        !std::isfinite(prediction) || imitation + prediction == 0)
      throw ValueError("odm::pretrain::LossWeights: eta_i = " + std::to_string(imitation) +
                       ", eta_p = " + std::to_string(prediction) +
                       " (each finite and >= 0, not both 0)");
  }
};

// One batch's targets, in the layout the sampler's grids have: row b T + h is window b's step h.
template <class S>
struct PretrainTargets {
  Eigen::Ref<const RowMatrix<S>> actions;        // (B T) x K m: a_h
  Eigen::Ref<const RowMatrix<S>> observations;   // (B T) x K n: s_h's joint grid
  Eigen::Ref<const RowMatrix<S>> exteroception;  // (B T) x x
  Eigen::Ref<const RowMatrix<bool>> valid;       // B x T
};

template <class S>
class PretrainLoss {
 public:
  PretrainLoss(ad::Graph<S>& g, const model::OdmNetwork<S>& net, model::Layout layout,
               LossWeights weights)
      : layout_(layout), weights_(weights) {
    weights_.validate();
    if (net.head_rows != model::HeadRows::all_steps || !net.state_prediction.valid())
      throw ValueError("odm::pretrain::PretrainLoss: the network must have heads on every step "
                       "(build with HeadRows::all_steps)");
    action_target_ = g.input(net.action_mean.rows(), net.action_mean.cols(), ad::GradMode::none,
                             "action_target");
    state_target_ = g.input(net.state_prediction.rows(), net.state_prediction.cols(),
                            ad::GradMode::none, "state_target");
    keep_action_ = g.mask(net.action_mean.rows(), net.action_mean.cols());
    keep_state_ = g.mask(net.state_prediction.rows(), net.state_prediction.cols());
    imitation = g.let(ad::masked_mse(net.action_mean, action_target_, keep_action_), "imitation_mse");
    prediction = g.let(ad::masked_mse(net.state_prediction, state_target_, keep_state_), "prediction_mse");
    total = weights_.prediction > 0
                ? g.let(imitation * S(weights_.imitation) + prediction * S(weights_.prediction), "loss")
                : g.let(imitation * S(weights_.imitation), "loss");
  }

  // Copies the targets and sets which cells count.
  void set_targets(const model::OdmNetwork<S>& net, const PretrainTargets<S>& t) {
    const env::Morphology& first = *net.morphology;  // each sample's cells: its own morphology's
    const Index B = net.batch, T = net.window, K = first.joints, n = first.obs_per_joint,
                m = first.act_per_joint, x = first.extero;
    auto check = [&](const char* what, Index rows, Index cols, Index want_rows, Index want_cols) {
      if (rows != want_rows || cols != want_cols)
        throw ShapeError(std::string("odm::pretrain::PretrainLoss::set_targets: ") + what + " is " +
                         shape_string(rows, cols) + ", body '" + first.name + "' (B " +
                         std::to_string(B) + ", T " + std::to_string(T) + ") needs " +
                         shape_string(want_rows, want_cols));
    };
    check("actions", t.actions.rows(), t.actions.cols(), B * T, K * m);
    check("observations", t.observations.rows(), t.observations.cols(), B * T, K * n);
    check("exteroception", t.exteroception.rows(), t.exteroception.cols(), x > 0 ? B * T : t.exteroception.rows(), x);
    check("valid", t.valid.rows(), t.valid.cols(), B, T);
    auto at = action_target_.value();
    auto st = state_target_.value();
    bool* ka = keep_action_.mutable_data();
    bool* ks = keep_state_.mutable_data();
    const Index wa = K * m, ws = K * n + x;
    const bool interleaved = layout_ == model::Layout::interleaved;
    for (Index b = 0; b < B; ++b) {
      const env::Morphology& mo = *net.morphologies[std::size_t(net.sample_morphology[std::size_t(b)])];
      for (Index h = 0; h < T; ++h) {
        const Index r = b * T + h;
        const bool real = t.valid(b, h);
        for (Index k = 0; k < K; ++k)
          for (Index s = 0; s < m; ++s) {
            const bool keep = real && mo.act_mask(k, s);
            ka[r * wa + k * m + s] = keep;
            at(r, k * m + s) = keep ? t.actions(r, k * m + s) : S(0);
          }
        // The step whose state row r predicts, and whether that prediction counts.
        const Index target_h = interleaved ? h : h + 1;
        const bool counts = interleaved ? (h > 0 && t.valid(b, h - 1)) : (h + 1 < T && real);
        const Index tr = b * T + target_h;
        for (Index k = 0; k < K; ++k)
          for (Index f = 0; f < n; ++f) {
            const bool keep = counts && mo.obs_mask(k, f);
            ks[r * ws + k * n + f] = keep;
            st(r, k * n + f) = keep ? t.observations(tr, k * n + f) : S(0);
          }
        for (Index c = 0; c < x; ++c) {
          ks[r * ws + K * n + c] = counts;
          st(r, K * n + c) = counts ? t.exteroception(tr, c) : S(0);
        }
      }
    }
  }

  const LossWeights& weights() const { return weights_; }
  model::Layout layout() const { return layout_; }
  const ad::Mask& kept_actions() const { return keep_action_; }
  const ad::Mask& kept_states() const { return keep_state_; }

  ad::Var<S> total;       // L, 1 x 1: what backward starts from
  ad::Var<S> imitation;   // MSE(a-hat, a) over kept cells
  ad::Var<S> prediction;  // MSE(s-hat, s) over kept cells

 private:
  model::Layout layout_;
  LossWeights weights_;
  ad::Var<S> action_target_, state_target_;
  ad::Mask keep_action_, keep_state_;
};

}  // namespace odm::pretrain
