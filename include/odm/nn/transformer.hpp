// Pre-LayerNorm transformer blocks (GPT-2's arrangement) and stacks of them.
//
//   x = x + SelfAttention(LN1(x))            causal for a decoder, key-masked for an encoder
//   x = x + CrossAttention(LNc(x), memory)   only in blocks built with cross attention
//   x = x + FC2(act(FC1(LN2(x))))            ffn width configurable, ReLU (ODM) or tanh
//
// A stack holds a std::vector of identical blocks and runs them in a loop, so its type does not
// grow with depth: 12 blocks compile as fast as 1. Names follow a state_dict:
// blocks.0.ln1.weight, blocks.0.attn.q.weight, blocks.0.fc1.bias, ln_f.weight.
#pragma once

#include <optional>
#include <random>
#include <string>
#include <vector>

#include "odm/ad/ops/elementwise.hpp"
#include "odm/ad/ops/gather.hpp"
#include "odm/ad/ops/transcendental.hpp"
#include "odm/nn/attention.hpp"
#include "odm/nn/layer_norm.hpp"
#include "odm/nn/linear.hpp"
#include "odm/nn/mlp.hpp"

namespace odm::nn {

struct BlockOptions {
  Index ffn_width = 0;   // hidden width of the feed-forward part; 0 means 4 x width
  bool cross = false;    // add a cross-attention sub-layer over a memory
  Activation activation = Activation::relu;
};

template <class S, Index Heads, Index Width = ad::Dynamic>
class TransformerBlock {
 public:
  explicit TransformerBlock(Index width, BlockOptions options = {})
      : ln1(width),
        attn(width),
        ln2(width),
        fc1(width, options.ffn_width > 0 ? options.ffn_width : 4 * width),
        fc2(options.ffn_width > 0 ? options.ffn_width : 4 * width, width),
        activation_(options.activation) {
    if (options.cross) {
      ln_cross.emplace(width);
      cross_attn.emplace(width);
    }
  }
  TransformerBlock()
    requires(Width != ad::Dynamic)
      : TransformerBlock(Width) {}

  Index width() const { return attn.width(); }
  bool has_cross() const { return cross_attn.has_value(); }

  void reset(std::mt19937_64& rng) {
    ln1.reset(), attn.reset(rng), ln2.reset(), fc1.reset(rng), fc2.reset(rng);
    if (cross_attn) ln_cross->reset(), cross_attn->reset(rng);
  }

  // Adds the block's statements to g (four, five with cross attention); returns its output.
  ad::Var<S> operator()(ad::Graph<S>& g, ad::Var<S> x, const AttentionContext& self,
                        std::optional<ad::Var<S>> memory = std::nullopt,
                        const AttentionContext* cross = nullptr) const {
    if (x.cols() != width())
      throw_shape_mismatch("odm::nn::TransformerBlock", "input width differs from the block's",
                           x.rows(), x.cols(), x.rows(), width());
    if (has_cross() != memory.has_value())
      throw UsageError(std::string("odm::nn::TransformerBlock: ") +
                       (has_cross() ? "this block has cross attention: pass a memory"
                                    : "this block has no cross attention, but a memory was passed"));
    const auto h = g.let(ln1(x));
    x = g.let(x + attn(h, self));
    if (memory) {
      const auto hc = g.let((*ln_cross)(x));
      x = g.let(x + (*cross_attn)(hc, *memory, cross ? *cross : AttentionContext{self.batch}));
    }
    const auto f = activation_ == Activation::relu ? g.let(ad::relu(fc1(ln2(x))))
                                                   : g.let(ad::tanh(fc1(ln2(x))));
    return g.let(x + fc2(f));
  }

  // Only the outputs at rows `rows` (one per sequence, the sequence's last position): the
  // values of operator() at those rows, but the queries, the output projection and the
  // feed-forward part run on those rows alone; keys and values still read every row. The last
  // position of a causal sequence sees every key (the offset rule), so `self` applies as it is.
  // For acting, where only the newest step's output is read.
  ad::Var<S> at_rows(ad::Graph<S>& g, ad::Var<S> x, const ad::Indices& rows,
                     const AttentionContext& self) const {
    if (x.cols() != width())
      throw_shape_mismatch("odm::nn::TransformerBlock", "input width differs from the block's",
                           x.rows(), x.cols(), x.rows(), width());
    if (has_cross())
      throw UsageError("odm::nn::TransformerBlock::at_rows: a block with cross attention is not supported");
    const auto h = g.let(ln1(x));
    auto y = g.let(ad::gather_rows(x, rows) + attn(ad::gather_rows(h, rows), h, self));
    const auto f = activation_ == Activation::relu ? g.let(ad::relu(fc1(ln2(y))))
                                                   : g.let(ad::tanh(fc1(ln2(y))));
    return g.let(y + fc2(f));
  }

  template <class F>
  void visit(F&& f) {
    f("ln1", ln1), f("attn", attn);
    if (cross_attn) f("ln_cross", *ln_cross), f("cross_attn", *cross_attn);
    f("ln2", ln2), f("fc1", fc1), f("fc2", fc2);
  }

  LayerNorm<S, Width> ln1;
  MultiHeadAttention<S, Heads, Width> attn;
  std::optional<LayerNorm<S, Width>> ln_cross;
  std::optional<MultiHeadAttention<S, Heads, Width>> cross_attn;
  LayerNorm<S, Width> ln2;
  Linear<S, Width, ad::Dynamic> fc1;
  Linear<S, ad::Dynamic, Width> fc2;

 private:
  Activation activation_;
};

// `layers` identical blocks and a final LayerNorm (ln_f). The context decides what it is: an
// encoder (causal false, a key mask for padding, e.g. ODM's morphology encoder over joints) or a
// decoder (causal true, e.g. ODM's GPT-2 over time steps; with cross blocks it attends a memory).
template <class S, Index Heads, Index Width = ad::Dynamic>
class TransformerStack {
 public:
  TransformerStack(Index layers, Index width, BlockOptions options = {}, bool final_norm = true) {
    if (layers <= 0) throw ShapeError("odm::nn::TransformerStack: needs at least one layer");
    blocks.reserve(std::size_t(layers));
    for (Index i = 0; i < layers; ++i) blocks.emplace_back(width, options);
    if (final_norm) ln_f.emplace(width);
  }
  Index layers() const { return Index(blocks.size()); }
  Index width() const { return blocks.front().width(); }

  void reset(std::mt19937_64& rng) {
    for (auto& b : blocks) b.reset(rng);
    if (ln_f) ln_f->reset();
  }

  ad::Var<S> operator()(ad::Graph<S>& g, ad::Var<S> x, const AttentionContext& self,
                        std::optional<ad::Var<S>> memory = std::nullopt,
                        const AttentionContext* cross = nullptr) const {
    for (const auto& b : blocks) x = b(g, x, self, memory, cross);
    return ln_f ? g.let((*ln_f)(x)) : x;
  }

  // The output at each sequence's last position only (self.batch rows, sequence b's at row b):
  // operator()'s rows L - 1, 2 L - 1, ... of a batch of sequences of L tokens, with the last
  // block and ln_f computed on those rows alone (TransformerBlock::at_rows). No cross attention.
  ad::Var<S> last_positions(ad::Graph<S>& g, ad::Var<S> x, const AttentionContext& self) const {
    if (self.batch < 1 || x.rows() % self.batch != 0)
      throw ShapeError("odm::nn::TransformerStack::last_positions: " + std::to_string(x.rows()) +
                       " rows are not " + std::to_string(self.batch) + " sequences of equal length");
    const Index L = x.rows() / self.batch;
    ad::Indices last = g.indices(self.batch);
    for (Index b = 0; b < self.batch; ++b) last.mutable_data()[b] = b * L + L - 1;
    for (std::size_t i = 0; i + 1 < blocks.size(); ++i) x = blocks[i](g, x, self);
    x = blocks.back().at_rows(g, x, last, self);
    return ln_f ? g.let((*ln_f)(x)) : x;
  }

  template <class F>
  void visit(F&& f) {
    for (std::size_t i = 0; i < blocks.size(); ++i) f("blocks." + std::to_string(i), blocks[i]);
    if (ln_f) f("ln_f", *ln_f);
  }

  std::vector<TransformerBlock<S, Heads, Width>> blocks;
  std::optional<LayerNorm<S, Width>> ln_f;
};

}  // namespace odm::nn
