// The layer contract, and the one visitor that names a module's parameters.
//
// A layer is a plain struct with `visit(f)`, calling f(name, member) for each parameter (a
// Param) and each sub-layer (anything with visit). Names join with dots into the paths a
// PyTorch state_dict uses ("blocks.0.attn.weight"), so one walk serves the optimizer, freezing,
// initialisation and checkpoints.
//
// How a layer is called, one rule for all (docs/design/0002 for statements and expressions):
//   * a leaf layer (Linear, LayerNorm, Embedding, MultiHeadAttention: one or a few nodes) takes
//     its operands and returns an expression, `auto y = layer(x)`, and touches no graph: the
//     caller decides where statements go, so a leaf fuses into a larger statement
//     (`g.let(x + attn(h, ctx))`, `g.let(relu(fc(x)))`) at no cost;
//   * a composite layer (Mlp, TransformerBlock, TransformerStack: a sequence of leaves) takes
//     the graph first, `ad::Var y = layer(g, x, ...)`, adds its own statements and returns the
//     last one as a Var, so its type stays shallow however deep the network.
#pragma once

#include <string>
#include <string_view>
#include <type_traits>
#include <vector>

#include "odm/ad/expression.hpp"

namespace odm::nn {

using ad::Param;

// A parameter seen through its slot: name, shape, value, gradient and frozen state, whatever
// compile-time shape its Param has.
// row_vector: the Param's type fixes one row (a bias, a LayerNorm gain), so PyTorch would hold
// it as a 1-D tensor; checkpoints store it with shape [cols].
template <class S>
struct NamedParam {
  std::string name;
  ad::Slot<S>* slot;
  bool row_vector = false;
  Index size() const { return slot->rows * slot->cols; }
  bool frozen() const { return slot->mode == ad::GradMode::none; }
  // Its gradient was written since the last optimizer step (ad::Slot::touched).
  bool touched() const { return slot->touched; }
};

// Calls f(path, param) for every parameter below module, depth first, in declaration order.
template <class Module, class F>
void for_each_param(Module& module, F&& f, const std::string& prefix = {}) {
  module.visit([&](std::string_view name, auto& member) {
    using M = std::remove_cvref_t<decltype(member)>;
    const std::string path = prefix + std::string(name);
    if constexpr (ad::is_param<M>::value) {
      f(path, member);
    } else {
      for_each_param(member, f, path + ".");
    }
  });
}

// Every parameter below module, as runtime-shaped handles with their dotted names.
template <class S, class Module>
std::vector<NamedParam<S>> parameters(Module& module) {
  std::vector<NamedParam<S>> out;
  for_each_param(module, [&](const std::string& name, auto& p) {
    using P = std::remove_cvref_t<decltype(p)>;
    static_assert(std::is_same_v<typename P::Scalar, S>,
                  "odm::nn::parameters<S>: the module holds parameters of another scalar type");
    out.push_back({name, p.slot(), P::RowsAtCompileTime == 1});
  });
  return out;
}

}  // namespace odm::nn
