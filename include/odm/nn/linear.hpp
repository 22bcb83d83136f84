// Linear: y = x W^T + b, with W stored out x in as PyTorch stores it (so checkpoints map
// one to one). In and Out may be compile-time (checked at compile time) or Dynamic.
#pragma once

#include <algorithm>
#include <cmath>
#include <random>
#include <utility>

#include "odm/ad/ops/linear.hpp"
#include "odm/nn/init.hpp"
#include "odm/nn/module.hpp"

namespace odm::nn {

template <class S, Index In = ad::Dynamic, Index Out = ad::Dynamic>
struct Linear {
  ad::Param<S, Out, In> weight;
  ad::Param<S, 1, Out> bias;

  Linear()
    requires(In != ad::Dynamic && Out != ad::Dynamic)
      : Linear(In, Out) {}
  Linear(Index in, Index out) : weight(out, in), bias(1, out) {}

  Index in_features() const { return weight.cols(); }
  Index out_features() const { return weight.rows(); }

  // PyTorch's default: U(-1/sqrt(in), 1/sqrt(in)) for weight and bias.
  void reset(std::mt19937_64& rng) {
    const double bound = 1.0 / std::sqrt(double(std::max<Index>(in_features(), 1)));
    init::uniform(weight, -bound, bound, rng);
    init::uniform(bias, -bound, bound, rng);
  }

  template <ad::Operand X>
  auto operator()(X&& x) const {
    return ad::linear(std::forward<X>(x), weight, bias);
  }

  template <class F>
  void visit(F&& f) {
    f("weight", weight);
    f("bias", bias);
  }
};

}  // namespace odm::nn
