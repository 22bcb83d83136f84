// OdmModel: the Online Decision MetaMorphFormer (the paper's model section and Fig. 2).
//
// One shared backbone and, per body family, its task-specific modules (body_modules.hpp):
//
//   joint tokens   o^e = Embed_o(o) + pos,  a^e = Embed_a(a_{t-1}) + pos     (B T K) x e
//   Enc_M          o^p = Enc_M(o^e), a^p = Enc_M(a^e)   pre-LN, padded joints masked as keys
//   step tokens    s^p = MLP_s([o^p_1..K, Embed_x(x)]),  a^p = MLP_a([a^p_1..K])   + timestep
//   prompt         Prompt = MLP(descriptor(K, n, m, x, cells present))            1 token
//   time model     GPT-2, causal, key-masked for steps before the episode start, over
//                    interleaved: [Prompt, BOS, a_{-1}, s_0, a_0, s_1, ..., a_{T-2}, s_{T-1}]
//                    step_tokens: [Prompt, W [a^p_{t-1}, s^p_t] for t < T]
//   refinements    a-hat += Attn(a-hat, o^p of s_t),  s-hat += Attn(s-hat, a^p of a_{t-1})
//   heads          mean = Proj_a(a-hat), value = Proj_V(h at s_t), next state = Proj_s(s-hat)
//
// Rows are sample-major everywhere (row b T + h is step h of sample b; its joints follow at
// (b T + h) K + k), the order ObservationBatch uses (docs/design/0041), so nothing is reordered
// but the one gather that interleaves the token kinds. The layout choices, the prompt's inputs and
// what the paper leaves open are in docs/design/0044 and 0045.
//
// build() adds one body's network for B windows of T steps to a graph; only that body's modules
// and the backbone enter it, so a backward touches nothing of another body (0040). A network may
// serve several morphologies of one family at once (bodies in one padded layout, docs/design/
// 0068): each sample names its own (ModelBatch::morphology_of), and its masks (padded joints as
// keys, cells zeroed and left out of the heads) and its prompt are that morphology's.
#pragma once

#include <algorithm>
#include <cmath>
#include <optional>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include "odm/ad/ops/broadcast.hpp"
#include "odm/ad/ops/elementwise.hpp"
#include "odm/ad/ops/gather.hpp"
#include "odm/ad/ops/shape.hpp"
#include "odm/env/morphology.hpp"
#include "odm/model/body_modules.hpp"
#include "odm/model/config.hpp"
#include "odm/nn/attention.hpp"
#include "odm/nn/embedding.hpp"
#include "odm/nn/linear.hpp"
#include "odm/nn/transformer.hpp"

namespace odm::model {

// What the prompt reads of a body (docs/design/0045): eight numbers, log(1 + count) each.
inline constexpr Index kDescriptorWidth = 8;
inline Eigen::RowVectorXd morphology_descriptor(const env::Morphology& m) {
  Index joints_present = 0;
  for (Index k = 0; k < m.joints; ++k) joints_present += m.obs_mask.row(k).any() ? 1 : 0;
  const double v[kDescriptorWidth] = {double(m.joints),          double(m.obs_per_joint),
                                      double(m.act_per_joint),   double(m.extero),
                                      double(joints_present),    double(m.obs_mask.count()),
                                      double(m.act_mask.count()), double(m.flat_obs_size())};
  Eigen::RowVectorXd d(kDescriptorWidth);
  for (Index i = 0; i < kDescriptorWidth; ++i) d[i] = std::log1p(v[i]);
  return d;
}

// B windows of T steps for one body, sample-major (row b T + h, joints at (b T + h) K + k).
// Masked cells, padded joints, steps before the episode start and a_{h-1} where step h - 1 is
// outside the window or the episode may hold anything: set_inputs zeroes them.
template <class S>
struct ModelBatch {
  Eigen::Ref<const RowMatrix<S>> observations;      // (B T K) x n
  Eigen::Ref<const RowMatrix<S>> exteroception;     // (B T) x x (no columns when x = 0)
  Eigen::Ref<const RowMatrix<S>> previous_actions;  // (B T K) x m, row h holds a_{h-1}
  Eigen::Ref<const RowMatrix<bool>> valid;          // B x T, a suffix of each row; h = T-1 valid
  Eigen::Ref<const RowMatrix<Index>> timesteps;     // B x T, step of its episode (>= 0 where valid)
  // B entries: which of the network's morphologies each sample is (null: the first; a network
  // of several morphologies needs it).
  const Index* morphology_of = nullptr;
};

// The masks a step's morphology gives its encoding, for `rows` steps: padded joints as keys of
// Enc_M and zeroed after it, and the cells the heads keep. With one morphology the cells are one
// row for all; with several, one row per step.
template <class S>
struct StepMasks {
  ad::Mask obs_keys, act_keys;         // rows x K
  ad::Var<S> obs_present, act_present;  // (rows K) x 1, 0/1
  ad::Var<S> state_cells, action_cells; // 1 or rows x (K n + x), 1 or rows x K m, 0/1
};

// Which rows the heads are computed for.
enum class HeadRows {
  all_steps,  // B T rows: pretraining (every step's action and next state)
  last_step,  // B rows, the window's current step: acting and PPO (no state prediction)
};

// One body's network in one graph: its data inputs (filled by set_inputs) and its outputs.
template <class S>
struct OdmNetwork {
  Index batch = 0, window = 0, body = -1, sequence = 0;  // B, T, family index, tokens a window
  HeadRows head_rows = HeadRows::all_steps;
  const env::Morphology* morphology = nullptr;             // the first of morphologies
  std::vector<const env::Morphology*> morphologies;         // what a sample may be (one: constants)
  std::vector<Index> sample_morphology;                     // B: set_inputs' morphology_of
  StepMasks<S> masks;                                       // per step with several morphologies
  ad::Indices prompt_of_sample;                             // B, with several morphologies
  ad::Var<S> action_cells;                                  // 1 x K m, or per head row
  ad::Var<S> observations, exteroception, previous_actions;  // data
  ad::Mask time_keys;                                         // B x sequence
  ad::Indices state_timesteps, action_timesteps;              // B T
  // Outputs. Rows: B T (all_steps) or B (last_step), sample-major.
  ad::Var<S> action_mean;       // K m grid; masked cells exactly 0
  ad::Var<S> value;             // 1
  ad::Var<S> state_prediction;  // K n grid then x; masked cells 0; all_steps only.
                                // interleaved: row h predicts s_h from history through a_{h-1};
                                // step_tokens: row h predicts s_{h+1}
  ad::Var<S> log_std;           // 1 x K m
};

template <class S, Index Heads = 2>
class OdmModel {
 public:
  using Scalar = S;
  static constexpr Index heads = Heads;

  OdmModel(ModelConfig config, const std::vector<BodyFamily>& families)
      : config_(validated(std::move(config))),
        morphology_encoder_(config_.encoder_layers, config_.width, {config_.encoder_ffn}),
        time_model_(config_.time_layers, config_.width, {config_.time_ffn}),
        timestep_(config_.timestep_buckets, config_.width),
        bos_(1, config_.width) {
    const Index e = config_.width;
    if (config_.prompt) prompt_.emplace(std::vector<Index>{kDescriptorWidth, e, e});
    if (config_.refine_action) refine_action_.emplace(e);
    if (config_.refine_state) refine_state_.emplace(e);
    if (config_.layout == Layout::step_tokens) step_token_.emplace(2 * e, e);
    if (families.empty()) throw ValueError("odm::model::OdmModel: needs at least one body family");
    bodies_.reserve(families.size());
    for (const auto& f : families) {
      f.validate();
      if (find_family(f.name) >= 0)
        throw ValueError("odm::model::OdmModel: body family '" + f.name + "' given twice");
      bodies_.emplace_back(f, e, config_.embed_hidden, config_.token_hidden,
                           config_.projector_hidden);
    }
  }

  const ModelConfig& config() const { return config_; }
  Index window() const { return config_.window; }
  Index family_count() const { return Index(bodies_.size()); }
  const BodyFamily& family(Index i) const { return bodies_[std::size_t(i)].family; }
  BodyModules<S>& body(const std::string& family) { return bodies_[std::size_t(require(family))]; }

  void reset(std::mt19937_64& rng) {
    morphology_encoder_.reset(rng), time_model_.reset(rng);
    nn::init::normal(timestep_.weight, 0.0, 0.02, rng);
    nn::init::normal(bos_, 0.0, 0.02, rng);
    if (prompt_) prompt_->reset(rng);
    if (refine_action_) refine_action_->reset(rng);
    if (refine_state_) refine_state_->reset(rng);
    if (step_token_) step_token_->reset(rng);
    for (auto& b : bodies_) b.reset(rng);
  }

  // Names: the backbone at the top level, each family under bodies.<family>.
  template <class F>
  void visit(F&& f) {
    visit_backbone(f);
    for (auto& b : bodies_) f("bodies." + b.family.name, b);
  }
  template <class F>
  void visit_backbone(F&& f) {
    f("morphology_encoder", morphology_encoder_), f("time_model", time_model_);
    f("timestep", timestep_), f("bos", bos_);
    if (prompt_) f("prompt", *prompt_);
    if (refine_action_) f("refine_action", *refine_action_);
    if (refine_state_) f("refine_state", *refine_state_);
    if (step_token_) f("step_token", *step_token_);
  }
  // The parameters one body's graph uses: the backbone and bodies.<family>.*.
  std::vector<nn::NamedParam<S>> parameters_for(const std::string& family) {
    BackboneView backbone{this};
    auto out = nn::parameters<S>(backbone);
    auto& b = bodies_[std::size_t(require(family))];
    for (auto& p : nn::parameters<S>(b)) {
      p.name = "bodies." + family + "." + p.name;
      out.push_back(std::move(p));
    }
    return out;
  }

  // Adds the network of body `morphology` (of family `family`) for B windows of `window` steps.
  OdmNetwork<S> build(ad::Graph<S>& g, const std::string& family, const env::Morphology& morphology,
                      Index batch, Index window, HeadRows head_rows = HeadRows::all_steps) const {
    return build(g, family, std::vector<const env::Morphology*>{&morphology}, batch, window, head_rows);
  }
  // The same for samples of several morphologies of the family (they must outlive the network);
  // set_inputs then takes each sample's (ModelBatch::morphology_of).
  OdmNetwork<S> build(ad::Graph<S>& g, const std::string& family,
                      const std::vector<const env::Morphology*>& morphologies, Index batch,
                      Index window, HeadRows head_rows = HeadRows::all_steps) const {
    const Index fi = require(family);
    const BodyModules<S>& body = bodies_[std::size_t(fi)];
    if (morphologies.empty()) throw ValueError("odm::model::OdmModel::build: no morphology given");
    for (const env::Morphology* m : morphologies) check_fits(body.family, *m);
    const env::Morphology& morphology = *morphologies.front();
    const bool per_sample = morphologies.size() > 1;
    if (batch < 1 || window < 1)
      throw ValueError("odm::model::OdmModel::build: batch and window must be >= 1 (got " +
                       std::to_string(batch) + ", " + std::to_string(window) + ")");
    if (window > config_.window)
      throw ValueError("odm::model::OdmModel::build: window " + std::to_string(window) +
                       " exceeds the model's T_w = " + std::to_string(config_.window));
    const Index B = batch, T = window, BT = B * T;
    const bool interleaved = config_.layout == Layout::interleaved;
    const Index p = prompt_ ? 1 : 0;
    OdmNetwork<S> net;
    net.batch = B, net.window = T, net.body = fi, net.head_rows = head_rows;
    net.morphology = &morphology;
    net.morphologies = morphologies;
    net.sample_morphology.assign(std::size_t(B), 0);
    net.sequence = interleaved ? p + 1 + 2 * T : p + T;
    const Index L = net.sequence;

    const StepTokens tokens = encode_steps(g, body, morphology, BT, per_sample);
    net.masks = tokens.masks;
    net.observations = tokens.observations;
    net.exteroception = tokens.exteroception;
    net.previous_actions = tokens.previous_actions;
    net.state_timesteps = g.indices(BT);
    net.action_timesteps = g.indices(BT);
    auto s_tok = g.let(tokens.state + timestep_(net.state_timesteps));
    auto a_tok = g.let(tokens.action + timestep_(net.action_timesteps));
    const ad::Var<S> seq = assemble_sequence(g, morphologies, a_tok, s_tok, B, T, &net.prompt_of_sample);
    net.time_keys = g.mask(B, L);
    auto out = time_model_(g, seq, nn::AttentionContext{B, true, net.time_keys});

    // Latents the heads read: at s_h (action, value) and at a_{h-1} (state prediction).
    ad::Indices at_state = g.indices(BT), at_action = g.indices(BT);
    for (Index b = 0; b < B; ++b)
      for (Index h = 0; h < T; ++h) {
        at_state.mutable_data()[b * T + h] = b * L + (interleaved ? p + 2 + 2 * h : p + h);
        at_action.mutable_data()[b * T + h] = b * L + (interleaved ? p + 1 + 2 * h : p + h);
      }
    auto h_state = g.let(ad::gather_rows(out, at_state));
    ad::Var<S> a_hat = h_state;
    if (refine_action_)
      a_hat = g.let(a_hat + (*refine_action_)(a_hat, tokens.o_z, tokens.joints_obs));
    ad::Var<S> v_lat = h_state;
    net.action_cells = tokens.masks.action_cells;
    if (head_rows == HeadRows::last_step) {
      ad::Indices last = g.indices(B);
      for (Index b = 0; b < B; ++b) last.mutable_data()[b] = b * T + T - 1;
      a_hat = g.let(ad::gather_rows(a_hat, last));
      v_lat = g.let(ad::gather_rows(v_lat, last));
      if (per_sample) net.action_cells = g.let(ad::gather_rows(tokens.masks.action_cells, last));
    }
    const Index R = a_hat.rows();
    if (per_sample)
      net.action_mean = g.let(ad::mul(body.proj_a(g, a_hat), net.action_cells), "action_mean");
    else
      net.action_mean = g.let(
          ad::mul(body.proj_a(g, a_hat), ad::broadcast_rows(tokens.masks.action_cells, R)), "action_mean");
    net.value = body.proj_v(g, v_lat);
    net.log_std = body.log_std.var();
    if (head_rows == HeadRows::all_steps) {
      ad::Var<S> s_hat = interleaved ? g.let(ad::gather_rows(out, at_action)) : h_state;
      if (refine_state_)
        s_hat = g.let(s_hat + (*refine_state_)(s_hat, tokens.a_z, tokens.joints_act));
      if (per_sample)
        net.state_prediction =
            g.let(ad::mul(body.proj_s(g, s_hat), tokens.masks.state_cells), "state_prediction");
      else
        net.state_prediction =
            g.let(ad::mul(body.proj_s(g, s_hat), ad::broadcast_rows(tokens.masks.state_cells, BT)),
                  "state_prediction");
    }
    return net;
  }

  // Copies a batch into the network's inputs, zeroing what must not count (masked cells,
  // padded joints, steps before the episode start, previous actions outside the episode), and
  // sets the time padding mask and the timestep indices. Allocates nothing.
  void set_inputs(OdmNetwork<S>& net, const ModelBatch<S>& in) const {
    auto ext = net.exteroception.valid() ? net.exteroception.value()
                                         : ad::MatrixMap<S>(nullptr, net.batch * net.window, 0);
    if (net.morphologies.size() > 1) {
      read_morphologies(net.morphologies, in, net.batch, net.sample_morphology.data(), "set_inputs");
      for (Index b = 0; b < net.batch; ++b) {
        const env::Morphology& mo = *net.morphologies[std::size_t(net.sample_morphology[std::size_t(b)])];
        for (Index h = 0; h < net.window; ++h) write_step_masks(net.masks, b * net.window + h, mo);
        if (prompt_) net.prompt_of_sample.mutable_data()[b] = net.sample_morphology[std::size_t(b)];
      }
    }
    write_batch(bodies_[std::size_t(net.body)].family, net.morphologies, net.sample_morphology.data(),
                in, net.batch, net.window,
                net.observations.value(), ext, net.previous_actions.value(),
                net.state_timesteps.mutable_data(), net.action_timesteps.mutable_data(),
                net.time_keys.mutable_data(), "set_inputs");
  }

 private:
  template <class, Index>
  friend class ActingNetwork;

  // set_inputs' checks and zeroing, into storage of the network's shapes: obs (B T K) x n, ext
  // (B T) x x, act (B T K) x m, timesteps B T each, keys B x sequence. Allocates nothing.
  // Each sample's morphology (of several) from in.morphology_of into `which` (B entries).
  static void read_morphologies(const std::vector<const env::Morphology*>& morphologies,
                                const ModelBatch<S>& in, Index B, Index* which, const char* caller) {
    if (in.morphology_of == nullptr)
      throw UsageError(std::string("odm::model::OdmModel::") + caller + ": the network serves " +
                       std::to_string(morphologies.size()) + " morphologies; the batch must say " +
                       "which each sample is (ModelBatch::morphology_of)");
    for (Index b = 0; b < B; ++b) {
      const Index i = in.morphology_of[b];
      if (i < 0 || i >= Index(morphologies.size()))
        throw ValueError(std::string("odm::model::OdmModel::") + caller + ": sample " +
                         std::to_string(b) + "'s morphology " + std::to_string(i) +
                         " is out of range [0, " + std::to_string(morphologies.size()) + ")");
      which[b] = i;
    }
  }

  // Row r's masks (of the steps a StepMasks covers) as morphology mo gives them.
  static void write_step_masks(const StepMasks<S>& t, Index r, const env::Morphology& mo) {
    const Index K = mo.joints, n = mo.obs_per_joint, m = mo.act_per_joint;
    bool* ok = t.obs_keys.mutable_data() + r * K;
    bool* ak = t.act_keys.mutable_data() + r * K;
    auto op = t.obs_present.value();
    auto ap = t.act_present.value();
    for (Index k = 0; k < K; ++k) {
      ok[k] = mo.obs_mask.row(k).any();
      ak[k] = mo.act_mask.row(k).any();
      op(r * K + k, 0) = ok[k] ? S(1) : S(0);
      ap(r * K + k, 0) = ak[k] ? S(1) : S(0);
    }
    auto sc = t.state_cells.value();
    auto ac = t.action_cells.value();
    const Index c = sc.rows() > 1 ? r : 0;
    for (Index k = 0; k < K; ++k) {
      for (Index f = 0; f < n; ++f) sc(c, k * n + f) = mo.obs_mask(k, f) ? S(1) : S(0);
      for (Index s = 0; s < m; ++s) ac(c, k * m + s) = mo.act_mask(k, s) ? S(1) : S(0);
    }
    for (Index x = 0; x < mo.extero; ++x) sc(c, K * n + x) = S(1);
  }

  template <class O, class X, class A>
  void write_batch(const BodyFamily& f, const std::vector<const env::Morphology*>& morphologies,
                   const Index* which, const ModelBatch<S>& in, Index B, Index T, O&& obs, X&& ext,
                   A&& act, Index* state_timesteps, Index* action_timesteps, bool* keys,
                   const char* caller) const {
    const env::Morphology& first = *morphologies.front();
    const Index K = f.joints, BT = B * T;
    const Index n = f.obs_per_joint, m = f.act_per_joint;
    auto check = [&](const char* what, Index rows, Index cols, Index want_rows, Index want_cols) {
      if (rows != want_rows || cols != want_cols)
        throw ShapeError(std::string("odm::model::OdmModel::") + caller + ": " + what + " is " +
                         shape_string(rows, cols) + ", body '" + first.name + "' (family '" + f.name +
                         "', B " + std::to_string(B) + ", T " + std::to_string(T) + ") needs " +
                         shape_string(want_rows, want_cols));
    };
    check("observations", in.observations.rows(), in.observations.cols(), BT * K, n);
    check("exteroception", in.exteroception.rows(), in.exteroception.cols(),
          f.extero > 0 ? BT : in.exteroception.rows(), f.extero);
    check("previous_actions", in.previous_actions.rows(), in.previous_actions.cols(), BT * K, m);
    check("valid", in.valid.rows(), in.valid.cols(), B, T);
    check("timesteps", in.timesteps.rows(), in.timesteps.cols(), B, T);
    const bool interleaved = config_.layout == Layout::interleaved;
    const Index p = prompt_ ? 1 : 0, L = interleaved ? p + 1 + 2 * T : p + T;
    const Index last_bucket = config_.timestep_buckets - 1;
    for (Index b = 0; b < B; ++b) {
      const env::Morphology& mo = *morphologies[std::size_t(which ? which[b] : 0)];
      for (Index h = 0; h < T; ++h) {
        const Index r = b * T + h;
        const bool valid = in.valid(b, h);
        const bool prev_valid = h > 0 && in.valid(b, h - 1);
        if (valid && in.timesteps(b, h) < 0)
          throw ValueError(std::string("odm::model::OdmModel::") + caller + ": timestep " +
                           std::to_string(in.timesteps(b, h)) + " at sample " + std::to_string(b) +
                           ", step " + std::to_string(h) + " (needs >= 0)");
        for (Index k = 0; k < K; ++k) {
          for (Index c = 0; c < n; ++c)
            obs(r * K + k, c) = valid && mo.obs_mask(k, c) ? in.observations(r * K + k, c) : S(0);
          for (Index c = 0; c < m; ++c)
            act(r * K + k, c) =
                prev_valid && mo.act_mask(k, c) ? in.previous_actions(r * K + k, c) : S(0);
        }
        for (Index c = 0; c < f.extero; ++c) ext(r, c) = valid ? in.exteroception(r, c) : S(0);
        const Index t = valid ? std::min(in.timesteps(b, h), last_bucket) : 0;
        state_timesteps[r] = t;
        action_timesteps[r] = prev_valid ? std::max<Index>(t - 1, 0) : 0;
        bool* row = keys + b * L;
        if (interleaved) {
          row[p + 1 + 2 * h] = prev_valid;
          row[p + 2 + 2 * h] = valid;
        } else {
          row[p + h] = valid;
        }
      }
      bool* row = keys + b * L;
      for (Index j = 0; j < p + (interleaved ? 1 : 0); ++j) row[j] = true;  // prompt, BOS
    }
  }


  // The joint tokens of `rows` steps, through the shared encoder, and the step tokens made from
  // them (before the timestep embedding, which depends on where a step sits in its window).
  // Padded joints are keys of no one and are zeroed before the step MLPs read them.
  struct StepTokens {
    ad::Var<S> observations, exteroception, previous_actions;  // data, (rows K) x n, rows x x, ...
    ad::Var<S> o_z, a_z;                 // encoded joints, (rows K) x e, padded joints 0
    ad::Var<S> state, action;            // s^p, a^p without timestep, rows x e
    nn::AttentionContext joints_obs, joints_act;
    StepMasks<S> masks;                  // set from `morphology` for every row
  };
  // Token rows a pass from which Enc_M runs observations and actions as one batch.
  static constexpr Index kOnePassMinRows = 6;
  // per_sample: the cell masks get a row per step (several morphologies), else one.
  StepTokens encode_steps(ad::Graph<S>& g, const BodyModules<S>& body,
                          const env::Morphology& morphology, Index rows,
                          bool per_sample = false) const {
    const Index e = config_.width, K = body.family.joints;
    StepTokens t;
    t.observations = g.input(rows * K, body.family.obs_per_joint, ad::GradMode::none, "observations");
    if (body.family.extero > 0)
      t.exteroception = g.input(rows, body.family.extero, ad::GradMode::none, "exteroception");
    t.previous_actions =
        g.input(rows * K, body.family.act_per_joint, ad::GradMode::none, "previous_actions");
    StepMasks<S>& mk = t.masks;
    // One mask for both Enc_M passes (below): the observations' keys, then the actions'.
    const ad::Mask both_keys = g.mask(2 * rows, K);
    mk.obs_keys = ad::Mask(both_keys.mutable_data(), rows, K, both_keys.owner());
    mk.act_keys = ad::Mask(both_keys.mutable_data() + rows * K, rows, K, both_keys.owner());
    mk.obs_present = g.input(rows * K, 1, ad::GradMode::none, "joint_has_observations");
    mk.act_present = g.input(rows * K, 1, ad::GradMode::none, "joint_has_actions");
    const Index cell_rows = per_sample ? rows : 1;
    mk.state_cells = g.input(cell_rows, body.family.state_width(), ad::GradMode::none, "state_cells");
    mk.action_cells = g.input(cell_rows, body.family.action_width(), ad::GradMode::none, "action_cells");
    for (Index r = 0; r < rows; ++r) write_step_masks(mk, r, morphology);
    const auto& obs_keys = mk.obs_keys;
    const auto& act_keys = mk.act_keys;
    const auto& obs_present = mk.obs_present;
    const auto& act_present = mk.act_present;
    ad::Indices joint_ids = g.indices(rows * K);
    for (Index r = 0; r < rows * K; ++r) joint_ids.mutable_data()[r] = r % K;

    t.joints_obs = {rows, false, obs_keys}, t.joints_act = {rows, false, act_keys};
    auto o_e = g.let(body.embed_o(g, t.observations) + body.joint_position(joint_ids));
    auto a_e = g.let(body.embed_a(g, t.previous_actions) + body.joint_position(joint_ids));
    // Enc_M over the observations' and the actions' joint tokens as one batch of 2 rows
    // sequences: each product reads its weight once for both, which for acting's few rows
    // (12 for one Unimal copy) is most of its cost. Under kOnePassMinRows token rows a pass, a
    // product runs as row updates reading the weight in place (kernels/gemm.hpp, few rows),
    // where two passes cost less than one of twice the rows (hopper, one copy). 0058.
    if (rows * K >= kOnePassMinRows) {
      auto p_both = morphology_encoder_(g, g.let(ad::concat_rows(o_e, a_e)),
                                        nn::AttentionContext{2 * rows, false, both_keys});
      t.o_z = g.let(ad::mul(ad::slice_rows(p_both, 0, rows * K), ad::broadcast_cols(obs_present, e)));
      t.a_z = g.let(ad::mul(ad::slice_rows(p_both, rows * K, rows * K), ad::broadcast_cols(act_present, e)));
    } else {
      auto o_p = morphology_encoder_(g, o_e, t.joints_obs);
      auto a_p = morphology_encoder_(g, a_e, t.joints_act);
      t.o_z = g.let(ad::mul(o_p, ad::broadcast_cols(obs_present, e)));
      t.a_z = g.let(ad::mul(a_p, ad::broadcast_cols(act_present, e)));
    }
    ad::Var<S> s_in = body.embed_x
                          ? g.let(ad::concat_cols(ad::merge_rows(t.o_z, K),
                                                  (*body.embed_x)(g, t.exteroception)))
                          : g.let(ad::merge_rows(t.o_z, K));
    t.state = body.state_token(g, s_in);
    t.action = body.action_token(g, g.let(ad::merge_rows(t.a_z, K)));
    return t;
  }

  // The time model's input: B sequences of L rows, assembled by one gather from the prompt, BOS
  // and the step tokens (a_tok, s_tok: (B T) x e, sample-major, timesteps added).
  // With several morphologies the prompt is computed for each and gathered per sample through
  // *prompt_of_sample (B indices the caller fills).
  ad::Var<S> assemble_sequence(ad::Graph<S>& g, const std::vector<const env::Morphology*>& morphologies,
                               const ad::Var<S>& a_tok, const ad::Var<S>& s_tok, Index B,
                               Index T, ad::Indices* prompt_of_sample) const {
    const bool interleaved = config_.layout == Layout::interleaved;
    const Index p = prompt_ ? 1 : 0, BT = B * T, L = interleaved ? p + 1 + 2 * T : p + T;
    ad::Indices order = g.indices(B * L);
    std::vector<Index> ord(std::size_t(B * L));
    for (Index b = 0; b < B; ++b) {
      Index* row = ord.data() + b * L;
      if (p) row[0] = b;  // prompt rows come first in the parts
      if (interleaved) {
        row[p] = p * B + b;  // BOS
        for (Index h = 0; h < T; ++h) {
          row[p + 1 + 2 * h] = (p + 1) * B + b * T + h;       // a_{h-1}
          row[p + 2 + 2 * h] = (p + 1) * B + BT + b * T + h;  // s_h
        }
      } else {
        for (Index h = 0; h < T; ++h) row[p + h] = p * B + b * T + h;
      }
    }
    order.assign(Eigen::Map<const Eigen::Matrix<Index, Eigen::Dynamic, 1>>(ord.data(), B * L));
    ad::Var<S> prompt_rows;
    if (prompt_) {
      const Index D = Index(morphologies.size());
      auto d = g.input(D, kDescriptorWidth, ad::GradMode::none, "morphology_descriptor");
      Eigen::MatrixXd descriptors(D, kDescriptorWidth);
      for (Index i = 0; i < D; ++i) descriptors.row(i) = morphology_descriptor(*morphologies[std::size_t(i)]);
      d.assign(descriptors);
      if (D == 1) {
        prompt_rows = g.let(ad::broadcast_rows((*prompt_)(g, d), B));
      } else {
        *prompt_of_sample = g.indices(B);
        for (Index b = 0; b < B; ++b) prompt_of_sample->mutable_data()[b] = 0;
        prompt_rows = g.let(ad::gather_rows((*prompt_)(g, d), *prompt_of_sample));
      }
    }
    if (interleaved) {
      auto bos = g.let(ad::broadcast_rows(bos_, B));
      return prompt_ ? g.let(ad::gather_rows(ad::concat_rows(prompt_rows, bos, a_tok, s_tok), order))
                     : g.let(ad::gather_rows(ad::concat_rows(bos, a_tok, s_tok), order));
    }
    auto step = g.let((*step_token_)(ad::concat_cols(a_tok, s_tok)));
    return prompt_ ? g.let(ad::gather_rows(ad::concat_rows(prompt_rows, step), order))
                   : g.let(ad::gather_rows(step, order));
  }

  struct BackboneView {
    OdmModel* m;
    template <class F>
    void visit(F&& f) {
      m->visit_backbone(f);
    }
  };
  static ModelConfig validated(ModelConfig c) {
    c.validate(Heads);
    return c;
  }
  Index find_family(const std::string& name) const {
    for (std::size_t i = 0; i < bodies_.size(); ++i)
      if (bodies_[i].family.name == name) return Index(i);
    return -1;
  }
  Index require(const std::string& name) const {
    const Index i = find_family(name);
    if (i < 0) {
      std::string known;
      for (const auto& b : bodies_) known += (known.empty() ? "" : ", ") + b.family.name;
      throw ValueError("odm::model::OdmModel: no modules for body family '" + name +
                       "' (this model holds: " + known + ")");
    }
    return i;
  }
  static void check_fits(const BodyFamily& f, const env::Morphology& m) {
    m.validate();
    if (m.joints != f.joints || m.obs_per_joint != f.obs_per_joint ||
        m.act_per_joint != f.act_per_joint || m.extero != f.extero)
      throw ValueError("odm::model::OdmModel: body '" + m.name + "' has K, n, m, x = " +
                       std::to_string(m.joints) + ", " + std::to_string(m.obs_per_joint) + ", " +
                       std::to_string(m.act_per_joint) + ", " + std::to_string(m.extero) +
                       "; family '" + f.name + "' is " + std::to_string(f.joints) + ", " +
                       std::to_string(f.obs_per_joint) + ", " + std::to_string(f.act_per_joint) +
                       ", " + std::to_string(f.extero));
  }

  ModelConfig config_;
  nn::TransformerStack<S, Heads> morphology_encoder_;
  nn::TransformerStack<S, Heads> time_model_;
  nn::Embedding<S> timestep_;
  ad::Param<S> bos_;
  std::optional<nn::Mlp<S>> prompt_;
  std::optional<nn::MultiHeadAttention<S, Heads>> refine_action_, refine_state_;
  std::optional<nn::Linear<S>> step_token_;
  std::vector<BodyModules<S>> bodies_;
};

}  // namespace odm::model
