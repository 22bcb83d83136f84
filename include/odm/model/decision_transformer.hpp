// The Decision Transformer (Chen et al. 2021): a GPT over (R, s, a) tokens, trained offline to
// predict each step's action from the return still to come, the states and the earlier actions.
//
//   per step t:  e_t = embed_timestep(t)
//                R_t -> embed_return(R_t) + e_t,  s_t -> embed_state(s_t) + e_t,
//                a_t -> embed_action(a_t) + e_t
//   tokens       R_0 s_0 a_0 R_1 s_1 a_1 ... (3 T per window), LayerNorm (embed_ln), dropout
//   transformer  causal GPT-2 blocks (pre-LN, ReLU feed-forward of 4 x width, ln_f), a padding
//                key mask (windows are padded on the left), dropout on both residual branches
//   action head  a-hat_t = tanh(predict_action(h at s_t's token))
//
// The names follow the DT code's module names (embed_timestep.weight, embed_state.bias,
// transformer.blocks.0.attn.q.weight, predict_action.weight) so a checkpoint maps one to one on
// tests/torch/dt_reference.py. The token interleave costs nothing: the three embeddings side by
// side, (B T) x 3W, are in row-major memory the (3 B T) x W token rows, R, s, a for each step.
// Differences from the DT code (docs/design/0070): no dropout on the attention probabilities
// (odm's fused attention has no mask input for them), and layers are initialised as PyTorch's
// defaults with the transformer's matrices N(0, 0.02) as GPT-2's _init_weights (without GPT-2's
// extra 1/sqrt(2 L) on the output projections).
#pragma once

#include <optional>
#include <random>
#include <string>
#include <vector>

#include "odm/ad/graph.hpp"
#include "odm/ad/ops/mse.hpp"
#include "odm/ad/ops/shape.hpp"
#include "odm/ad/ops/transcendental.hpp"
#include "odm/nn/dropout.hpp"
#include "odm/nn/embedding.hpp"
#include "odm/nn/layer_norm.hpp"
#include "odm/nn/linear.hpp"
#include "odm/nn/parameters.hpp"
#include "odm/nn/transformer.hpp"

namespace odm::model {

// The DT paper's gym settings by default (FACTS.md: context 20, width 128, 3 layers, 1 head,
// dropout 0.1; max_ep_len 1000 timestep rows).
struct DtConfig {
  Index state_dim = 0, act_dim = 0;
  Index context = 20;        // K: steps per window (3 K tokens)
  Index width = 128;
  Index layers = 3;
  Index max_timestep = 1000; // rows of the timestep embedding; later steps use the last row
  double dropout = 0.1;

  void validate() const {
    const std::string op = "odm::model::DtConfig: ";
    auto positive = [&](const char* name, Index v) {
      if (v <= 0) throw ValueError(op + name + " is " + std::to_string(v) + ", must be positive");
    };
    positive("state_dim", state_dim), positive("act_dim", act_dim), positive("context", context);
    positive("width", width), positive("layers", layers), positive("max_timestep", max_timestep);
    if (!(dropout >= 0 && dropout < 1))
      throw ValueError(op + "dropout is " + std::to_string(dropout) + ", must lie in [0, 1)");
  }
};

template <class S>
class DecisionTransformer {
 public:
  using Scalar = S;
  static constexpr Index kHeads = 1;  // the paper's one head

  explicit DecisionTransformer(const DtConfig& c)
      : embed_timestep((c.validate(), c.max_timestep), c.width),
        embed_return(1, c.width),
        embed_state(c.state_dim, c.width),
        embed_action(c.act_dim, c.width),
        embed_ln(c.width),
        transformer(c.layers, c.width, nn::BlockOptions{4 * c.width, false, nn::Activation::relu}),
        predict_action(c.width, c.act_dim),
        config_(c) {}

  const DtConfig& config() const { return config_; }

  void reset(std::mt19937_64& rng) {
    embed_timestep.reset(rng);
    embed_return.reset(rng), embed_state.reset(rng), embed_action.reset(rng);
    embed_ln.reset();
    transformer.reset(rng);
    for (auto& b : transformer.blocks)  // GPT-2: matrices N(0, 0.02), biases 0
      for (nn::Linear<S>* l : {&b.attn.q, &b.attn.k, &b.attn.v, &b.attn.o})
        nn::init::normal(l->weight, 0.0, 0.02, rng), nn::init::constant(l->bias, 0.0);
    for (auto& b : transformer.blocks) {
      nn::init::normal(b.fc1.weight, 0.0, 0.02, rng), nn::init::constant(b.fc1.bias, 0.0);
      nn::init::normal(b.fc2.weight, 0.0, 0.02, rng), nn::init::constant(b.fc2.bias, 0.0);
    }
    predict_action.reset(rng);
  }

  template <class F>
  void visit(F&& f) {
    f("embed_timestep", embed_timestep), f("embed_return", embed_return);
    f("embed_state", embed_state), f("embed_action", embed_action), f("embed_ln", embed_ln);
    f("transformer", transformer), f("predict_action", predict_action);
  }

  nn::Embedding<S> embed_timestep;
  nn::Linear<S> embed_return, embed_state, embed_action;
  nn::LayerNorm<S> embed_ln;
  nn::TransformerStack<S, kHeads> transformer;
  nn::Linear<S> predict_action;

 private:
  DtConfig config_;
};

// What a DtGraph is for: training adds dropout masks, the action targets and the loss; acting
// is forward only (no adjoints, no dropout).
enum class DtGraphMode { training, acting };

// One Decision Transformer over B windows of K steps, bound once, replayed every step.
// Row b * K + t of the per-step inputs is window b's step t; padding sits at the front of a
// window (valid false), as the window sampler and the acting agent write them.
template <class S>
class DtGraph {
 public:
  DtGraph(const DecisionTransformer<S>& m, Index batch, DtGraphMode mode)
      : g(mode == DtGraphMode::training ? ad::GraphMode::training : ad::GraphMode::forward_only),
        batch_(batch), context_(m.config().context) {
    if (batch <= 0) throw ValueError("odm::model::DtGraph: batch is " + std::to_string(batch) + ", must be positive");
    const DtConfig& c = m.config();
    const Index B = batch, K = c.context, W = c.width, rows = B * K, tokens = 3 * rows;
    const bool training = mode == DtGraphMode::training;
    states = g.input(rows, c.state_dim, ad::GradMode::none, "states");
    actions = g.input(rows, c.act_dim, ad::GradMode::none, "actions");
    returns_to_go = g.input(rows, 1, ad::GradMode::none, "returns_to_go");
    timesteps = g.indices(rows);
    valid = g.mask(B, K);
    key_mask = g.mask(B, 3 * K);
    auto drop = [&](ad::Var<S> x) -> ad::Var<S> {  // x .* mask: the masks are inputs the trainer refills
      if (!training || c.dropout == 0) return x;
      dropout_masks.push_back(g.input(x.rows(), x.cols(), ad::GradMode::none, "dropout_mask"));
      dropout_masks.back().value().setOnes();
      return g.let(ad::mul(x, dropout_masks.back()));
    };
    const auto time = g.let(m.embed_timestep(timesteps));
    const auto r = g.let(m.embed_return(returns_to_go) + time);
    const auto s = g.let(m.embed_state(states) + time);
    const auto a = g.let(m.embed_action(actions) + time);
    const auto side_by_side = g.let(ad::concat_cols(r, s, a));       // (B K) x 3W
    auto x = drop(g.let(m.embed_ln(ad::reshape(side_by_side, tokens, W))));  // (3 B K) x W
    const nn::AttentionContext ctx{B, true, key_mask};
    for (const auto& blk : m.transformer.blocks) {
      const auto h = g.let(blk.ln1(x));
      x = g.let(x + drop(g.let(blk.attn(h, ctx))));
      const auto f = g.let(ad::relu(blk.fc1(blk.ln2(x))));
      x = g.let(x + drop(g.let(blk.fc2(f))));
    }
    const auto y = g.let((*m.transformer.ln_f)(x));
    const auto state_tokens = g.let(ad::slice_cols(ad::reshape(y, rows, 3 * W), W, W));  // h at s_t
    action_pred = g.let(ad::tanh(m.predict_action(state_tokens)), "action_pred");
    if (training) {
      target_actions = g.input(rows, c.act_dim, ad::GradMode::none, "target_actions");
      keep = g.mask(rows, c.act_dim);
      loss = g.let(ad::masked_mse(action_pred, *target_actions, *keep), "loss");
    }
  }
  DtGraph(const DtGraph&) = delete;
  DtGraph& operator=(const DtGraph&) = delete;

  Index batch() const { return batch_; }
  Index context() const { return context_; }

  // After filling valid: the key mask (each step's three tokens) and, when training, the loss's
  // row mask follow from it.
  void masks_from_valid() {
    const Index B = batch_, K = context_;
    bool* km = key_mask.mutable_data();
    const bool* v = valid.data();
    for (Index b = 0; b < B; ++b)
      for (Index t = 0; t < K; ++t)
        km[b * 3 * K + 3 * t] = km[b * 3 * K + 3 * t + 1] = km[b * 3 * K + 3 * t + 2] = v[b * K + t];
    if (keep) {
      const Index na = keep->cols();
      bool* k = keep->mutable_data();
      for (Index i = 0; i < B * K; ++i)
        for (Index j = 0; j < na; ++j) k[i * na + j] = v[i];
    }
  }

  ad::Graph<S> g;
  ad::Var<S> states, actions, returns_to_go;  // (B K) x n_s, (B K) x n_a, (B K) x 1
  ad::Indices timesteps;                      // B K, each in [0, max_timestep)
  ad::Mask valid;                             // B x K: true for a real step
  ad::Mask key_mask;                          // B x 3K, from valid (masks_from_valid)
  std::vector<ad::Var<S>> dropout_masks;      // training: refilled by nn::Dropout::sample
  ad::Var<S> action_pred;                     // (B K) x n_a
  std::optional<ad::Var<S>> target_actions;   // training only
  std::optional<ad::Mask> keep;               // training only: (B K) x n_a, from valid
  std::optional<ad::Var<S>> loss;             // training only: MSE over the real steps

 private:
  Index batch_, context_;
};

}  // namespace odm::model
