// linear(x, W, b) = x W^T + broadcast_rows(b): the affine map of a Linear layer as one stored
// node. It is what matmul + broadcast_rows compute, fused: the GEMM writes the output and the
// bias is added in place, and backward takes db as the column sum of its own adjoint. Without the
// fusion the bias add would be a lazy root re-evaluated (with a replicate) by every consumer of
// the adjoint, which measured 2x slower for a 2-layer MLP (docs/benchmarks.md).
//
//   y = x W^T + b:   dx = G W,   dW = G^T x,   db = sum over rows of G
#pragma once

#include <utility>

#include "odm/ad/graph.hpp"
#include "odm/kernels/gemm.hpp"

namespace odm::ad {

template <class X, class W, class B>
class Linear : public StoredNode<Linear<X, W, B>, typename X::Scalar> {
 public:
  using Scalar = typename X::Scalar;
  static constexpr Index RowsAtCompileTime = X::RowsAtCompileTime;
  static constexpr Index ColsAtCompileTime = W::RowsAtCompileTime;
  static_assert(dims_compatible(X::ColsAtCompileTime, W::ColsAtCompileTime),
                "odm::ad::linear: input width differs from the weight's columns");
  static_assert(dims_compatible(B::ColsAtCompileTime, W::RowsAtCompileTime) &&
                    dims_compatible(B::RowsAtCompileTime, 1),
                "odm::ad::linear: bias must be 1 x (weight rows)");

  Linear(X x, W w, B b) : x_(std::move(x)), w_(std::move(w)), b_(std::move(b)) {
    if (x_.cols() != w_.cols())
      throw_shape_mismatch("odm::ad::linear", "input width differs from the weight's columns",
                           x_.rows(), x_.cols(), w_.rows(), w_.cols());
    if (b_.rows() != 1 || b_.cols() != w_.rows())
      throw_shape_mismatch("odm::ad::linear", "bias must be 1 x (weight rows)", w_.rows(),
                           w_.cols(), b_.rows(), b_.cols());
  }
  Index rows() const { return x_.rows(); }
  Index cols() const { return w_.rows(); }

  void bind_children(Graph<Scalar>& g) { x_.bind(g), w_.bind(g), b_.bind(g); }
  void forward_children() { x_.forward(), w_.forward(), b_.forward(); }
  bool children_require_grad() const {
    return x_.requires_grad() || w_.requires_grad() || b_.requires_grad();
  }

  void compute() {
    const Index in = x_.cols();
    kernels::gemm<Scalar>(rows(), cols(), in, x_.slot()->value, in, kernels::Trans::no,
                          w_.slot()->value, in, kernels::Trans::yes, this->slot_->value, cols(),
                          false);
    auto y = this->out();
    const auto b = b_.value();
    for (Index i = 0; i < rows(); ++i) y.row(i) += b;
  }

  void propagate() {
    const Scalar* g = this->slot_->grad;
    const Index M = rows(), N = cols(), K = x_.cols();
    if (x_.requires_grad()) {
      Slot<Scalar>& s = *x_.slot();
      kernels::gemm<Scalar>(M, K, N, g, N, kernels::Trans::no, w_.slot()->value, K,
                            kernels::Trans::no, s.grad, K, begin_write(s));
      x_.propagate();
    }
    if (w_.requires_grad()) {
      Slot<Scalar>& s = *w_.slot();
      kernels::gemm<Scalar>(N, K, M, g, N, kernels::Trans::yes, x_.slot()->value, K,
                            kernels::Trans::no, s.grad, K, begin_write(s));
      w_.propagate();
    }
    if (b_.requires_grad()) {
      Slot<Scalar>& s = *b_.slot();
      auto db = grad_of<Scalar, 1, ColsAtCompileTime>(s);
      if (!begin_write(s)) db.setZero();
      const auto G = this->out_grad();
      for (Index i = 0; i < M; ++i) db += G.row(i);
      b_.propagate();
    }
  }

 private:
  X x_;
  W w_;
  B b_;
};

template <Operand X, Operand W, Operand B>
  requires SameScalar<X, W> && SameScalar<X, B>
auto linear(X&& x, W&& w, B&& b) {
  return Linear<stored_t<X>, stored_t<W>, stored_t<B>>(
      stored(std::forward<X>(x)), stored(std::forward<W>(w)), stored(std::forward<B>(b)));
}

}  // namespace odm::ad
