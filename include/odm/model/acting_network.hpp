// ActingNetwork: the ODM model for acting, forward only, encoding one new step per copy a call
// (docs/design/0058).
//
// Acting for N copies reads each copy's window of its last T_w steps, but from one call to the
// next a window only moves by one step. So the network keeps, per copy and window position, the
// step tokens s^p and a^p (Enc_M and the step MLPs, before the timestep embedding) of the window
// it saw last, and when a copy's new window continues that one by one step (its earlier valid
// steps are the old window's later ones, compared exactly) it shifts the cached tokens and runs
// Enc_M on the new step only: 2 K joint tokens a copy instead of 2 K T_w. The time model, the
// refinement and the heads run on the assembled window each call (a key/value cache cannot be
// reused once the window slides: every layer above the first depends on the step that left).
//
// Anything else (the first call, a window that does not continue the last one, parameters
// changed) re-encodes every step of the window, one step position at a time through the same
// N-row encoder, so a copy's cached tokens are bit for bit the same however they were reached:
// a resumed run that rebuilds its cache from the saved windows continues exactly.
//
// Two forward-only graphs (ad::GraphMode::forward_only: no adjoints), built once: the encoder for
// N steps and the time model and heads for N windows. Nothing allocates after construction.
// The cache is only as fresh as the parameters: after an optimizer step or a checkpoint load,
// call parameters_changed() (rl::GaussianActor and rl::Ppo do).
//
// Several morphologies of one family (bodies in one padded layout): each copy names its own in
// every forward (ModelBatch::morphology_of) and gets its masks and prompt; the zero previous
// action's token, which depends on the mask, is kept per morphology. A copy that changes body
// does so at an episode start, where its earlier steps are outside the episode, so the cache
// still moves by one step.
#pragma once

#include <algorithm>
#include <string>
#include <utility>
#include <vector>

#include "odm/model/odm_model.hpp"

namespace odm::model {

template <class S, Index Heads = 2>
class ActingNetwork {
 public:
  using Model = OdmModel<S, Heads>;

  // The model must outlive the network; it acts for `copies` windows of the model's T_w steps.
  ActingNetwork(const Model& model, const std::string& family, env::Morphology morphology,
                Index copies)
      : ActingNetwork(model, family, std::vector<env::Morphology>{std::move(morphology)}, copies) {}
  // Copies of several morphologies of the family; forward() takes each copy's.
  ActingNetwork(const Model& model, const std::string& family,
                std::vector<env::Morphology> morphologies, Index copies)
      : model_(&model),
        body_index_(model.require(family)),
        morphologies_(std::move(morphologies)),
        copies_(copies),
        window_(model.config().window),
        encode_(ad::GraphMode::forward_only),
        heads_(ad::GraphMode::forward_only) {
    const BodyModules<S>& body = model.bodies_[std::size_t(body_index_)];
    if (morphologies_.empty()) throw ValueError("odm::model::ActingNetwork: no morphology given");
    for (const env::Morphology& m : morphologies_) {
      Model::check_fits(body.family, m);
      pointers_.push_back(&m);
    }
    per_sample_ = morphologies_.size() > 1;
    const env::Morphology& first = morphologies_.front();
    if (copies < 1)
      throw ValueError("odm::model::ActingNetwork: copies must be >= 1 (got " +
                       std::to_string(copies) + ")");
    const ModelConfig& c = model.config();
    const Index N = copies_, T = window_, K = body.family.joints, e = c.width;
    const bool interleaved = c.layout == Layout::interleaved;
    const Index p = model.prompt_ ? 1 : 0;
    sequence_ = interleaved ? p + 1 + 2 * T : p + T;

    tokens_ = model.encode_steps(encode_, body, first, N, per_sample_);

    state_cache_ = heads_.input(N * T, e, ad::GradMode::none, "state_token_cache");
    action_cache_ = heads_.input(N * T, e, ad::GradMode::none, "action_token_cache");
    current_joints_ = heads_.input(N * K, e, ad::GradMode::none, "current_joint_tokens");
    state_timesteps_ = heads_.indices(N * T);
    action_timesteps_ = heads_.indices(N * T);
    auto s_tok = heads_.let(state_cache_ + model.timestep_(state_timesteps_));
    auto a_tok = heads_.let(action_cache_ + model.timestep_(action_timesteps_));
    const ad::Var<S> seq =
        model.assemble_sequence(heads_, pointers_, a_tok, s_tok, N, T, &prompt_of_copy_);
    time_keys_ = heads_.mask(N, sequence_);
    // Only the newest state token's output is read (the sequence's last row in either layout):
    // the time model's last block runs its queries and feed-forward part on that row alone.
    auto h_state = model.time_model_.last_positions(heads_, seq, nn::AttentionContext{N, true, time_keys_});
    ad::Var<S> a_hat = h_state;
    if (model.refine_action_) {
      current_keys_ = heads_.mask(N, K);
      RowMatrix<bool> ok(N, K);
      for (Index k = 0; k < K; ++k) ok.col(k).setConstant(first.obs_mask.row(k).any());
      current_keys_.assign(ok);
      a_hat = heads_.let(a_hat + (*model.refine_action_)(a_hat, current_joints_,
                                                          nn::AttentionContext{N, false, current_keys_}));
    }
    action_cells_ = heads_.input(per_sample_ ? N : 1, body.family.action_width(), ad::GradMode::none,
                                 "action_cells");
    if (per_sample_) {
      action_cells_.value().setZero();
      action_mean_ = heads_.let(ad::mul(body.proj_a(heads_, a_hat), action_cells_), "action_mean");
    } else {
      action_cells_.assign(tokens_.masks.action_cells.value());
      action_mean_ = heads_.let(
          ad::mul(body.proj_a(heads_, a_hat), ad::broadcast_rows(action_cells_, N)), "action_mean");
    }
    value_ = body.proj_v(heads_, h_state);
    log_std_ = body.log_std.var();

    const Index n = body.family.obs_per_joint, m = body.family.act_per_joint, x = body.family.extero;
    staged_obs_.setZero(N * T * K, n), seen_obs_.setZero(N * T * K, n);
    staged_ext_.setZero(N * T, x), seen_ext_.setZero(N * T, x);
    staged_act_.setZero(N * T * K, m), seen_act_.setZero(N * T * K, m);
    seen_valid_.setConstant(N, T, false);
    zero_action_.setZero(Index(morphologies_.size()), e);
    which_.assign(std::size_t(N), 0);
    seen_which_.assign(std::size_t(N), 0);
  }
  ActingNetwork(const ActingNetwork&) = delete;
  ActingNetwork& operator=(const ActingNetwork&) = delete;

  Index copies() const { return copies_; }
  Index window() const { return window_; }
  const env::Morphology& morphology() const { return morphologies_.front(); }
  const std::vector<env::Morphology>& morphologies() const { return morphologies_; }

  // The heads for N windows of T_w steps (a ModelBatch as set_inputs takes, B = N): re-encodes
  // the newest step of every copy when each copy's window continues the last call's by one
  // step, every step otherwise. Allocates nothing.
  void forward(const ModelBatch<S>& windows) {
    const Model& mo = *model_;
    const Index N = copies_, T = window_;
    if (per_sample_) Model::read_morphologies(pointers_, windows, N, which_.data(), "ActingNetwork::forward");
    mo.write_batch(family(), pointers_, which_.data(), windows, N, T, staged_obs_, staged_ext_,
                   staged_act_, state_timesteps_.mutable_data(), action_timesteps_.mutable_data(),
                   time_keys_.mutable_data(), "ActingNetwork::forward");
    bool shift = warm_;
    for (Index b = 0; b < N && shift; ++b) shift = continues(windows, b);
    if (!shift) encode_zero_action();
    if (per_sample_) set_copy_masks();
    if (shift) {
      const Index e = state_cache_.cols();
      for (Index b = 0; b < N; ++b) {  // window positions 1..T-1 move to 0..T-2
        S* s = state_cache_.value().data() + b * T * e;
        S* a = action_cache_.value().data() + b * T * e;
        std::copy(s + e, s + T * e, s);
        std::copy(a + e, a + T * e, a);
      }
      encode_position(windows, T - 1);
      encoded_steps_ = 1;
    } else {
      encoded_steps_ = 0;
      for (Index h = 0; h < T; ++h) encoded_steps_ += encode_position(windows, h) ? 1 : 0;
    }
    // Where a step's previous action lies outside the window or the episode the model reads a
    // zero action (step_tokens: inside the step's token; interleaved: a masked key); a shifted
    // cache holds the real one there.
    for (Index b = 0; b < N; ++b)
      for (Index h = 0; h < T; ++h)
        if (h == 0 || !windows.valid(b, h - 1))
          action_cache_.value().row(b * T + h) = zero_action_.row(which_[std::size_t(b)]);
    std::swap(staged_obs_, seen_obs_);  // O(1): no copy, no allocation
    std::swap(staged_ext_, seen_ext_);
    std::swap(staged_act_, seen_act_);
    seen_valid_ = windows.valid;
    seen_which_ = which_;  // same size: no allocation
    warm_ = true;
    heads_.forward();
  }

  // Forget the cached tokens: the parameters changed (optimizer step, checkpoint load). The next
  // forward re-encodes every step.
  void parameters_changed() { warm_ = false; }

  // Re-encode every step at the next forward, parameters unchanged (for measuring the cache).
  void forget_tokens() { warm_ = false; }

  // Outputs of the last forward, N rows: the K m action grid (masked cells 0), V, and log-std.
  const ad::Var<S>& action_mean() const { return action_mean_; }
  const ad::Var<S>& value() const { return value_; }
  const ad::Var<S>& log_std() const { return log_std_; }
  // The action cells the mean keeps: 1 x K m, or N x K m (each copy's) with several morphologies.
  const ad::Var<S>& action_cells() const { return action_cells_; }
  // The graph the heads live in, for an adapter that adds statements after them (they run
  // at the end of every forward).
  ad::Graph<S>& heads_graph() { return heads_; }

  // Step positions the last forward ran through Enc_M (1: incremental, up to T_w: re-encoded).
  Index encoded_steps() const { return encoded_steps_; }
  std::size_t bytes_reserved() const { return encode_.bytes_reserved() + heads_.bytes_reserved(); }

 private:
  const BodyFamily& family() const { return model_->bodies_[std::size_t(body_index_)].family; }

  // Whether copy b's staged window is its last window moved by one step: every valid step h
  // < T - 1 is the last window's step h + 1 (observation, exteroception and, where it is inside
  // the episode and the window, the previous action), compared exactly as the model reads them.
  bool continues(const ModelBatch<S>& w, Index b) const {
    const Index T = window_, K = family().joints;
    const bool same_body = which_[std::size_t(b)] == seen_which_[std::size_t(b)];
    for (Index h = 0; h + 1 < T; ++h) {
      if (!w.valid(b, h)) continue;
      if (!seen_valid_(b, h + 1) || !same_body) return false;
      const Index now = b * T + h, then = now + 1;
      if (staged_obs_.middleRows(now * K, K) != seen_obs_.middleRows(then * K, K)) return false;
      if (staged_ext_.cols() > 0 && staged_ext_.row(now) != seen_ext_.row(then)) return false;
      if (h > 0 && w.valid(b, h - 1) &&
          staged_act_.middleRows(now * K, K) != seen_act_.middleRows(then * K, K))
        return false;
    }
    return true;
  }

  // a^p of a zero previous action, with the current parameters (one row of an all-zero pass);
  // with several morphologies one row each, N at a time.
  void encode_zero_action() {
    tokens_.observations.value().setZero();
    tokens_.previous_actions.value().setZero();
    if (tokens_.exteroception.valid()) tokens_.exteroception.value().setZero();
    const Index D = Index(morphologies_.size()), N = copies_;
    for (Index first = 0; first < D; first += N) {
      if (per_sample_)
        for (Index b = 0; b < N; ++b)
          Model::write_step_masks(tokens_.masks, b, morphologies_[std::size_t(std::min(first + b, D - 1))]);
      encode_.forward();
      for (Index b = 0; b < N && first + b < D; ++b)
        zero_action_.row(first + b) = tokens_.action.value().row(b);
    }
  }

  // Each copy's masks and prompt (several morphologies): the encoder's rows, the refinement's
  // keys, the action cells.
  void set_copy_masks() {
    const Index N = copies_, K = family().joints;
    for (Index b = 0; b < N; ++b) {
      const env::Morphology& m = morphologies_[std::size_t(which_[std::size_t(b)])];
      Model::write_step_masks(tokens_.masks, b, m);
      if (current_keys_.rows() > 0)
        for (Index k = 0; k < K; ++k) current_keys_.mutable_data()[b * K + k] = m.obs_mask.row(k).any();
      action_cells_.value().row(b) = tokens_.masks.action_cells.value().row(b);
      if (prompt_of_copy_.size() > 0) prompt_of_copy_.mutable_data()[b] = which_[std::size_t(b)];
    }
  }

  // Runs Enc_M and the step MLPs on window position h of every copy and stores the tokens there;
  // skipped (false) when no copy's step h is valid (its tokens are masked keys of no one).
  bool encode_position(const ModelBatch<S>& w, Index h) {
    const Index N = copies_, T = window_, K = family().joints;
    if (!w.valid.col(h).any()) return false;
    auto obs = tokens_.observations.value();
    auto act = tokens_.previous_actions.value();
    for (Index b = 0; b < N; ++b) {
      const Index r = b * T + h;
      obs.middleRows(b * K, K) = staged_obs_.middleRows(r * K, K);
      act.middleRows(b * K, K) = staged_act_.middleRows(r * K, K);
      if (staged_ext_.cols() > 0) tokens_.exteroception.value().row(b) = staged_ext_.row(r);
    }
    encode_.forward();
    const auto s = tokens_.state.value();
    const auto a = tokens_.action.value();
    for (Index b = 0; b < N; ++b) {
      state_cache_.value().row(b * T + h) = s.row(b);
      action_cache_.value().row(b * T + h) = a.row(b);
    }
    if (h == T - 1) current_joints_.value() = tokens_.o_z.value();
    return true;
  }

  const Model* model_;
  Index body_index_;
  std::vector<env::Morphology> morphologies_;
  std::vector<const env::Morphology*> pointers_;
  bool per_sample_ = false;
  Index copies_, window_, sequence_ = 0;
  ad::Graph<S> encode_, heads_;
  typename Model::StepTokens tokens_;
  ad::Var<S> state_cache_, action_cache_, current_joints_;
  ad::Indices state_timesteps_, action_timesteps_;
  ad::Mask time_keys_;
  ad::Var<S> action_mean_, value_, log_std_, action_cells_;
  ad::Mask current_keys_;          // N x K: the refinement's keys (with refine_action)
  ad::Indices prompt_of_copy_;     // N, with several morphologies
  std::vector<Index> which_, seen_which_;  // each copy's morphology, now and in the cache
  // The window as the model reads it (zeroed), this call's and the one the cache holds.
  RowMatrix<S> staged_obs_, seen_obs_, staged_ext_, seen_ext_, staged_act_, seen_act_;
  RowMatrix<bool> seen_valid_;
  RowMatrix<S> zero_action_;  // a^p of a zero action: morphologies x e
  bool warm_ = false;
  Index encoded_steps_ = 0;
};

}  // namespace odm::model
