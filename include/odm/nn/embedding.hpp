// Embedding: a table of learned rows looked up by index (timesteps, joint positions), named
// "weight" and initialised N(0, 1) as torch.nn.Embedding is.
#pragma once

#include <random>

#include "odm/ad/ops/gather.hpp"
#include "odm/nn/init.hpp"
#include "odm/nn/module.hpp"

namespace odm::nn {

template <class S, Index Dim = ad::Dynamic>
struct Embedding {
  ad::Param<S, ad::Dynamic, Dim> weight;

  Embedding(Index count, Index dim = Dim) : weight(count, dim) {
    if (count <= 0 || dim <= 0)
      throw ShapeError("odm::nn::Embedding: needs a positive count and width (got " +
                       shape_string(count, dim) + ")");
  }
  Index count() const { return weight.rows(); }
  Index dim() const { return weight.cols(); }

  void reset(std::mt19937_64& rng) { init::normal(weight, 0.0, 1.0, rng); }

  // Rows indices[i] of the table; an index outside [0, count) raises ValueError on forward.
  auto operator()(const ad::Indices& indices) const { return ad::gather_rows(weight, indices); }

  template <class F>
  void visit(F&& f) {
    f("weight", weight);
  }
};

}  // namespace odm::nn
