// The worked example of docs/ad.md: a node written outside odm, with its derivation.
//
//   y_i = x_i / |x_i|  for each row i (|.| the L2 norm, with eps against a zero row)
//   dy_i = (dx_i - y_i (y_i . dx_i)) / |x_i|
//   so, for an upstream adjoint g:  dx_i = (g_i - y_i (g_i . y_i)) / |x_i|
#pragma once

#include <cmath>

#include "odm/ad/graph.hpp"

namespace example {

using odm::Index;
namespace ad = odm::ad;

template <class A>
class RowNormalize : public ad::StoredNode<RowNormalize<A>, typename A::Scalar>,
                     public ad::UnaryChildren<A> {
 public:
  using Scalar = typename A::Scalar;
  static constexpr Index RowsAtCompileTime = A::RowsAtCompileTime;
  static constexpr Index ColsAtCompileTime = A::ColsAtCompileTime;

  explicit RowNormalize(A a) : ad::UnaryChildren<A>{std::move(a)} {}
  Index rows() const { return this->a_.rows(); }
  Index cols() const { return this->a_.cols(); }

  // Reserve per-row norms and dot products once; the steady state allocates nothing.
  void bind_scratch(ad::Graph<Scalar>& g) { norm_ = g.scratch(2 * rows()); }

  void compute() {  // the child's value is ready (it may be a lazy expression)
    auto y = this->out();
    y = this->a_.value();
    for (Index i = 0; i < rows(); ++i) {
      norm_[i] = std::sqrt(y.row(i).square().sum() + Scalar(1e-12));
      y.row(i) /= norm_[i];
    }
  }

  void propagate() {  // this node's adjoint is complete: hand the child its part
    if (!this->a_.requires_grad()) return;
    const auto y = this->value();
    const auto g = this->out_grad();
    ad::ArrayMap<Scalar, Dynamic, 1> dot(norm_ + rows(), rows(), 1);
    dot = (g * y).rowwise().sum();
    ad::ConstArrayMap<Scalar, Dynamic, 1> norm(norm_, rows(), 1);
    this->a_.backward((g - y * dot.replicate(1, cols())) / norm.replicate(1, cols()));
  }

 private:
  static constexpr Index Dynamic = ad::Dynamic;
  Scalar* norm_ = nullptr;
};

template <ad::Operand A>
auto row_normalize(A&& a) {
  return RowNormalize<ad::expr_t<A>>(ad::to_expr(std::forward<A>(a)));
}

}  // namespace example
