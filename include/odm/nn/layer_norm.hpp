// LayerNorm over the last dimension with a learned gain ("weight", ones) and bias (zeros), named
// as PyTorch's nn.LayerNorm names them.
#pragma once

#include <utility>

#include "odm/ad/ops/layer_norm.hpp"
#include "odm/nn/init.hpp"
#include "odm/nn/module.hpp"

namespace odm::nn {

template <class S, Index Width = ad::Dynamic>
struct LayerNorm {
  ad::Param<S, 1, Width> weight;
  ad::Param<S, 1, Width> bias;
  S eps = S(1e-5);

  LayerNorm()
    requires(Width != ad::Dynamic)
      : LayerNorm(Width) {}
  explicit LayerNorm(Index width, S epsilon = S(1e-5))
      : weight(1, width), bias(1, width), eps(epsilon) {
    reset();
  }
  void reset() {
    init::constant(weight, 1.0);
    init::constant(bias, 0.0);
  }

  template <ad::Operand X>
  auto operator()(X&& x) const {
    return ad::layer_norm(std::forward<X>(x), weight, bias, eps);
  }

  template <class F>
  void visit(F&& f) {
    f("weight", weight);
    f("bias", bias);
  }
};

}  // namespace odm::nn
