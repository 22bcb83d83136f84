// MetamorphActorCritic: MetaMorph's policy (Gupta et al. 2022; agrimgupta92/metamorph,
// algos/ppo/model.py) as an rl::ActorCritic over a padded layout (env/padded_layout.hpp), so
// one policy acts for copies of different bodies in one batch (docs/design/0069).
//
// Two networks of the same shape, one for the action mean (mu_net) and one for the value
// (v_net), each over the K limb tokens of a sample (no time axis):
//   e_k = limb_embed(o_k) sqrt(d) + pe_k                 per-limb embedding, learnt positions
//   h   = encoder(e) with padded limbs masked as keys    pre-LN blocks, ReLU, no final norm
//   y_k = decoder([h_k, relu(extero_encoder(x))])        the exteroception part only when x > 0
// mu_net's decoder gives each limb its m action means (padded slots forced to 0), v_net's one
// value per limb, averaged over the real limbs. The log-std is fixed (MetaMorph's ACTION_STD
// 0.9, not trained), so a padded slot's mean and log-std are constants and its term of log pi
// cancels exactly between the rollout's policy and the updated one: PPO needs no mask.
// Initialisation is MetaMorph's: limb_embed weight U(+-0.1), decoder weight U(+-0.01) with zero
// bias, pe ~ N(0, 1), attention in-projections Xavier-uniform with zero biases (PyTorch's
// nn.MultiheadAttention), everything else PyTorch's Linear default. Not reproduced: MetaMorph's
// dropout of 0.1 on the position embedding, which it leaves on while acting and training.
#pragma once

#include <cmath>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include "odm/ad/graph.hpp"
#include "odm/ad/ops/elementwise.hpp"
#include "odm/ad/ops/gather.hpp"
#include "odm/ad/ops/reduce.hpp"
#include "odm/ad/ops/shape.hpp"
#include "odm/env/padded_layout.hpp"
#include "odm/nn/init.hpp"
#include "odm/nn/linear.hpp"
#include "odm/nn/transformer.hpp"
#include "odm/rl/policy.hpp"

namespace odm::rl {

struct MetamorphConfig {
  Index width = 128;          // LIMB_EMBED_SIZE
  Index layers = 5;           // TRANSFORMER.NLAYERS
  Index ffn = 1024;           // TRANSFORMER.DIM_FEEDFORWARD
  Index extero_width = 64;    // exteroception encoder (used only when the layout has x > 0)
  double embed_init = 0.1;    // TRANSFORMER.EMBED_INIT
  double decoder_init = 0.01; // TRANSFORMER.DECODER_INIT
  double action_std = 0.9;    // MODEL.ACTION_STD, fixed

  void validate() const {
    auto bad = [](const std::string& what) { throw ValueError("odm::rl::MetamorphConfig: " + what); };
    if (width < 2 || width % 2 != 0) bad("width must be a positive multiple of the 2 heads, got " + std::to_string(width));
    if (layers < 1) bad("layers must be >= 1, got " + std::to_string(layers));
    if (ffn < 1) bad("ffn must be >= 1, got " + std::to_string(ffn));
    if (extero_width < 1) bad("extero_width must be >= 1, got " + std::to_string(extero_width));
    if (!(action_std > 0) || !std::isfinite(action_std)) bad("action_std must be finite and > 0");
    if (!(embed_init >= 0) || !(decoder_init >= 0)) bad("embed_init and decoder_init must be >= 0");
  }
};

// One of MetaMorph's two TransformerModels: tokens in, `out` values per token.
template <class S, Index Heads>
class LimbTransformer {
 public:
  LimbTransformer(const env::PaddedLayout& l, const MetamorphConfig& c, Index out)
      : limb_embed(l.features, c.width), pos_embedding(l.tokens, c.width),
        encoder(c.layers, c.width, {.ffn_width = c.ffn, .cross = false, .activation = nn::Activation::relu},
                /*final_norm=*/false),
        decoder(c.width + (l.extero > 0 ? c.extero_width : 0), out) {
    if (l.extero > 0) extero_encoder.emplace(l.extero, c.extero_width);
  }

  void reset(const MetamorphConfig& c, std::mt19937_64& rng) {
    limb_embed.reset(rng);
    nn::init::uniform(limb_embed.weight, -c.embed_init, c.embed_init, rng);
    nn::init::normal(pos_embedding, 0.0, 1.0, rng);
    encoder.reset(rng);
    const double d = double(c.width), xavier = std::sqrt(6.0 / (d + 3 * d));  // in_proj is 3d x d
    for (auto& b : encoder.blocks) {
      for (auto* p : {&b.attn.q, &b.attn.k, &b.attn.v}) {
        nn::init::uniform(p->weight, -xavier, xavier, rng);
        nn::init::constant(p->bias, 0.0);
      }
      nn::init::constant(b.attn.o.bias, 0.0);
    }
    if (extero_encoder) extero_encoder->reset(rng);
    decoder.reset(rng);
    nn::init::uniform(decoder.weight, -c.decoder_init, c.decoder_init, rng);
    nn::init::constant(decoder.bias, 0.0);
  }

  // tokens: (B K) x n; positions: r mod K for each row; extero: B x x and each token row's
  // sample (r / K), when the layout has exteroception. Returns (B K) x out.
  ad::Var<S> operator()(ad::Graph<S>& g, const ad::Var<S>& tokens, const ad::Indices& positions,
                        const ad::Var<S>* extero, const ad::Indices* sample_of_row,
                        const nn::AttentionContext& ctx, S scale) const {
    auto e = g.let(limb_embed(tokens) * scale + ad::gather_rows(pos_embedding, positions));
    auto h = encoder(g, e, ctx);
    if (!extero_encoder) return g.let(decoder(h));
    auto x = g.let(ad::relu((*extero_encoder)(*extero)));
    return g.let(decoder(ad::concat_cols(h, ad::gather_rows(x, *sample_of_row))));
  }

  template <class F>
  void visit(F&& f) {
    f("limb_embed", limb_embed);
    f("pos_embedding", pos_embedding);
    f("encoder", encoder);
    if (extero_encoder) f("extero_encoder", *extero_encoder);
    f("decoder", decoder);
  }

  nn::Linear<S> limb_embed;
  ad::Param<S> pos_embedding;  // K x d
  nn::TransformerStack<S, Heads> encoder;
  std::optional<nn::Linear<S>> extero_encoder;
  nn::Linear<S> decoder;
};

template <class S, Index Heads = 2>
class MetamorphActorCritic {
 public:
  using Scalar = S;
  struct Network {
    PolicyHeads<S> heads;
    ad::Var<S> tokens, extero, action_flags, value_weights, log_std;
    ad::Mask key_mask;
    ad::Indices positions, sample_of_row;
  };

  // `morphology` is a padded layout's (env::MultiBodyEnv::morphology()).
  MetamorphActorCritic(env::Morphology morphology, MetamorphConfig config = {})
      : morphology_(std::move(morphology)), layout_(env::PaddedLayout::of(morphology_)),
        config_(checked(config)), mu_net_(layout_, config_, layout_.slots),
        v_net_(layout_, config_, 1) {
    morphology_.validate();
  }

  void reset(std::mt19937_64& rng) {
    mu_net_.reset(config_, rng);
    v_net_.reset(config_, rng);
  }

  Network build(ad::Graph<S>& g, Index rows) const {
    const Index B = rows, K = layout_.tokens, m = layout_.slots;
    Network n;
    n.tokens = g.input(B * K, layout_.features, ad::GradMode::none, "limb_observations");
    n.extero = g.input(B, std::max<Index>(layout_.extero, 1), ad::GradMode::none, "exteroception");
    n.action_flags = g.input(B, K * m, ad::GradMode::none, "action_flags");
    n.value_weights = g.input(B, K, ad::GradMode::none, "limb_value_weights");
    n.log_std = g.input(1, K * m, ad::GradMode::none, "log_std");
    n.log_std.value().setConstant(S(std::log(config_.action_std)));
    n.key_mask = g.mask(B, K);
    n.positions = g.indices(B * K);
    n.sample_of_row = g.indices(B * K);
    for (Index r = 0; r < B * K; ++r) n.positions.mutable_data()[r] = r % K, n.sample_of_row.mutable_data()[r] = r / K;
    const nn::AttentionContext ctx{B, false, n.key_mask};
    const S scale = S(std::sqrt(double(config_.width)));
    const bool ext = layout_.extero > 0;
    auto mu = mu_net_(g, n.tokens, n.positions, ext ? &n.extero : nullptr, &n.sample_of_row, ctx, scale);
    auto v = v_net_(g, n.tokens, n.positions, ext ? &n.extero : nullptr, &n.sample_of_row, ctx, scale);
    n.heads.mean = g.let(ad::mul(ad::merge_rows(mu, K), n.action_flags), "action_mean");
    n.heads.value = g.let(ad::rowwise_sum(ad::mul(ad::merge_rows(v, K), n.value_weights)), "value");
    n.heads.log_std = n.log_std;
    return n;
  }

  // Splits each padded observation into limb tokens, exteroception and the flags.
  void set_observations(Network& n, const ObservationBatch<S>& batch) const {
    const Index B = n.value_weights.rows(), K = layout_.tokens, f = layout_.features;
    if (batch.rows() != B || batch.context() != 1 || batch.flat.rows() != B ||
        batch.flat.cols() != layout_.flat_obs_size())
      throw ShapeError("odm::rl::MetamorphActorCritic: observations are " +
                       shape_string(batch.flat.rows(), batch.flat.cols()) + ", the network takes " +
                       shape_string(B, layout_.flat_obs_size()) + " (one step per sample)");
    auto tokens = n.tokens.value();
    auto flags = n.action_flags.value();
    auto weights = n.value_weights.value();
    auto extero = n.extero.value();
    bool* keys = n.key_mask.mutable_data();
    const Index tf = layout_.token_flags_begin(), af = layout_.action_flags_begin();
    for (Index b = 0; b < B; ++b) {
      for (Index k = 0; k < K; ++k) tokens.row(b * K + k) = batch.flat.row(b).segment(k * f, f);
      if (layout_.extero > 0) extero.row(b) = batch.flat.row(b).segment(layout_.extero_begin(), layout_.extero);
      Index real = 0;
      for (Index k = 0; k < K; ++k) {
        keys[b * K + k] = batch.flat(b, tf + k) > S(0.5);
        real += keys[b * K + k];
      }
      if (real == 0)
        throw ValueError("odm::rl::MetamorphActorCritic: sample " + std::to_string(b) +
                         " has no real limb (its token flags are all 0)");
      for (Index k = 0; k < K; ++k) weights(b, k) = keys[b * K + k] ? S(1) / S(real) : S(0);
      for (Index s = 0; s < K * layout_.slots; ++s) flags(b, s) = batch.flat(b, af + s) > S(0.5) ? S(1) : S(0);
    }
  }

  template <class F>
  void visit(F&& f) {
    f("mu_net", mu_net_);
    f("v_net", v_net_);
  }
  std::vector<nn::NamedParam<S>> parameters() { return nn::parameters<S>(*this); }
  const env::Morphology& morphology() const { return morphology_; }
  const env::PaddedLayout& layout() const { return layout_; }
  const MetamorphConfig& config() const { return config_; }
  Index context_length() const { return 1; }

 private:
  static MetamorphConfig checked(MetamorphConfig c) {
    c.validate();
    return c;
  }
  env::Morphology morphology_;
  env::PaddedLayout layout_;
  MetamorphConfig config_;
  LimbTransformer<S, Heads> mu_net_, v_net_;
};

static_assert(ActorCritic<MetamorphActorCritic<float>>);

}  // namespace odm::rl
