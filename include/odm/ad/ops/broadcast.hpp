// broadcast_rows(v, n): a 1 x C row repeated as n rows (a bias added to every token);
// broadcast_cols(v, n): an R x 1 column repeated as n columns (a per-row scale or baseline).
// Both are lazy. Their adjoints are sums: dv = sum over the repeated rows (or columns) of g.
#pragma once

#include <utility>

#include "odm/ad/graph.hpp"

namespace odm::ad {

template <class A>
class BroadcastRows : public LazyNode<BroadcastRows<A>>, public UnaryChildren<A> {
 public:
  using Scalar = typename A::Scalar;
  static_assert(dims_compatible(A::RowsAtCompileTime, 1),
                "odm::ad::broadcast_rows: the operand must be a single row");
  static constexpr Index RowsAtCompileTime = Dynamic;
  static constexpr Index ColsAtCompileTime = A::ColsAtCompileTime;

  BroadcastRows(A a, Index n) : UnaryChildren<A>{std::move(a)}, n_(n) {
    if (this->a_.rows() != 1)
      throw_shape_mismatch("odm::ad::broadcast_rows", "the operand must be a single row",
                           this->a_.rows(), this->a_.cols(), 1, this->a_.cols());
    if (n < 0) throw_shape("odm::ad::broadcast_rows", "negative row count");
  }
  Index rows() const { return n_; }
  Index cols() const { return this->a_.cols(); }
  auto value() const { return this->a_.value().replicate(n_, 1); }
  template <class G>
  void backward(const G& g) {
    if (!this->a_.requires_grad()) return;
    // Row by row, so each pass reads g contiguously (it is row-major).
    Slot<Scalar>& s = *this->a_.slot();
    ArrayMap<Scalar, 1, ColsAtCompileTime> dv(s.grad, 1, cols());
    if (!begin_write(s)) dv.setZero();
    for (Index i = 0; i < n_; ++i) dv += g.row(i);
    this->a_.propagate();
  }

 private:
  Index n_;
};

template <class A>
class BroadcastCols : public LazyNode<BroadcastCols<A>>, public UnaryChildren<A> {
 public:
  using Scalar = typename A::Scalar;
  static_assert(dims_compatible(A::ColsAtCompileTime, 1),
                "odm::ad::broadcast_cols: the operand must be a single column");
  static constexpr Index RowsAtCompileTime = A::RowsAtCompileTime;
  static constexpr Index ColsAtCompileTime = Dynamic;

  BroadcastCols(A a, Index n) : UnaryChildren<A>{std::move(a)}, n_(n) {
    if (this->a_.cols() != 1)
      throw_shape_mismatch("odm::ad::broadcast_cols", "the operand must be a single column",
                           this->a_.rows(), this->a_.cols(), this->a_.rows(), 1);
    if (n < 0) throw_shape("odm::ad::broadcast_cols", "negative column count");
  }
  Index rows() const { return this->a_.rows(); }
  Index cols() const { return n_; }
  auto value() const { return this->a_.value().replicate(1, n_); }
  template <class G>
  void backward(const G& g) {
    if (this->a_.requires_grad()) this->a_.backward(g.rowwise().sum());
  }

 private:
  Index n_;
};

// The operand must be stored: a lazy one would be recomputed for every repeated row.
template <Operand A>
auto broadcast_rows(A&& a, Index n) {
  return BroadcastRows<stored_t<A>>(stored(std::forward<A>(a)), n);
}
template <Operand A>
auto broadcast_cols(A&& a, Index n) {
  return BroadcastCols<stored_t<A>>(stored(std::forward<A>(a)), n);
}

}  // namespace odm::ad
