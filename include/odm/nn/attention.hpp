// Multi-head attention: q, k, v and output projections around ad::attention, named as a
// state_dict would name them (attn.q.weight, attn.k.bias, attn.o.weight, ...).
//
// Heads is a template argument (the architecture fixes it); the width may be compile-time or
// run-time. Tokens are rows, sequence after sequence: x is (batch * len) x width.
#pragma once

#include <optional>
#include <random>

#include "odm/ad/graph.hpp"
#include "odm/ad/ops/attention.hpp"
#include "odm/nn/linear.hpp"

namespace odm::nn {

// How a batch of token rows is split into sequences, and which keys each query may see.
struct AttentionContext {
  Index batch = 1;                   // sequences stacked in the rows
  bool causal = false;               // query i sees keys j <= i (offset when lengths differ)
  std::optional<ad::Mask> key_mask = std::nullopt;  // batch x key_len, true where the key is a real token
};

template <class S, Index Heads, Index Width = ad::Dynamic>
struct MultiHeadAttention {
  static_assert(Heads > 0, "odm::nn::MultiHeadAttention: Heads must be positive");
  static_assert(Width == ad::Dynamic || Width % Heads == 0,
                "odm::nn::MultiHeadAttention: Width must be divisible by Heads");
  static constexpr Index heads = Heads;

  Linear<S, Width, Width> q, k, v, o;

  MultiHeadAttention()
    requires(Width != ad::Dynamic)
      : MultiHeadAttention(Width) {}
  explicit MultiHeadAttention(Index width) : q(width, width), k(width, width), v(width, width), o(width, width) {
    if (width <= 0 || width % Heads != 0)
      throw ShapeError("odm::nn::MultiHeadAttention: width " + std::to_string(width) +
                       " is not a positive multiple of " + std::to_string(Heads) + " heads");
  }
  Index width() const { return q.in_features(); }

  void reset(std::mt19937_64& rng) {
    q.reset(rng), k.reset(rng), v.reset(rng), o.reset(rng);
  }

  // A leaf layer (nn/module.hpp): returns the attention as one expression, which the caller
  // places in a statement of its own (g.let) or fuses into a larger one (a residual add).
  // Self-attention of x over itself.
  template <class X>
  auto operator()(const X& x, const AttentionContext& ctx) const {
    return (*this)(x, x, ctx);
  }
  // Cross-attention: queries from x, keys and values from memory.
  template <class X, class M>
  auto operator()(const X& x, const M& memory, const AttentionContext& ctx) const {
    const ad::AttentionShape shape{ctx.batch, Heads, ctx.causal};
    return o(ctx.key_mask ? ad::attention(q(x), k(memory), v(memory), shape, *ctx.key_mask)
                          : ad::attention(q(x), k(memory), v(memory), shape));
  }

  template <class F>
  void visit(F&& f) {
    f("q", q), f("k", k), f("v", v), f("o", o);
  }
};

}  // namespace odm::nn
