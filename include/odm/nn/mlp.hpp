// Mlp: Linear -> LayerNorm -> activation for each hidden width, then a final Linear.
// Each layer is one statement of the graph, so types stay shallow however deep the network.
#pragma once

#include <random>
#include <string>
#include <vector>

#include "odm/ad/graph.hpp"
#include "odm/ad/ops/elementwise.hpp"
#include "odm/ad/ops/transcendental.hpp"
#include "odm/nn/layer_norm.hpp"
#include "odm/nn/linear.hpp"

namespace odm::nn {

enum class Activation { relu, tanh };

template <class S>
class Mlp {
 public:
  // widths: input, hidden..., output (at least input and output).
  explicit Mlp(const std::vector<Index>& widths, Activation activation = Activation::relu)
      : activation_(activation) {
    if (widths.size() < 2) throw ShapeError("odm::nn::Mlp: needs an input and an output width");
    for (std::size_t i = 0; i + 1 < widths.size(); ++i) {
      linears_.emplace_back(widths[i], widths[i + 1]);
      if (i + 2 < widths.size()) norms_.emplace_back(widths[i + 1]);
    }
  }

  void reset(std::mt19937_64& rng) {
    for (auto& l : linears_) l.reset(rng);
    for (auto& n : norms_) n.reset();
  }

  // Adds this network's statements to g; returns the output.
  ad::Var<S> operator()(ad::Graph<S>& g, ad::Var<S> x) const {
    if (x.cols() != linears_.front().in_features())
      throw_shape_mismatch("odm::nn::Mlp", "input width differs from the first layer's", x.rows(),
                           x.cols(), x.rows(), linears_.front().in_features());
    for (std::size_t i = 0; i < norms_.size(); ++i) {
      if (activation_ == Activation::relu)
        x = g.let(ad::relu(norms_[i](linears_[i](x))));
      else
        x = g.let(ad::tanh(norms_[i](linears_[i](x))));
    }
    return g.let(linears_.back()(x));
  }

  template <class F>
  void visit(F&& f) {
    for (std::size_t i = 0; i < linears_.size(); ++i) {
      f("linears." + std::to_string(i), linears_[i]);
      if (i < norms_.size()) f("norms." + std::to_string(i), norms_[i]);
    }
  }

 private:
  std::vector<Linear<S>> linears_;
  std::vector<LayerNorm<S>> norms_;
  Activation activation_;
};

}  // namespace odm::nn
