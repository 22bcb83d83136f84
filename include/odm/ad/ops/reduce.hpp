// Reductions, all stored: sum and mean of everything (1 x 1), of each row (rowwise_*: R x 1) and
// of each column (colwise_*: 1 x C), named as Eigen names them. Their adjoints broadcast back:
// d(sum)/dx = 1, d(mean)/dx = 1/n. The mean of nothing is undefined and rejected when built;
// the sum of nothing is 0.
#pragma once

#include <utility>

#include "odm/ad/graph.hpp"

namespace odm::ad {

enum class Reduce { all, rows, cols };  // all: to 1x1; rows: one value per row; cols: per column

template <class A, Reduce How, bool Mean>
class Reduction : public StoredNode<Reduction<A, How, Mean>, typename A::Scalar>,
                  public UnaryChildren<A> {
 public:
  using Scalar = typename A::Scalar;
  static constexpr Index RowsAtCompileTime = How == Reduce::cols ? 1
                                             : How == Reduce::rows ? A::RowsAtCompileTime
                                                                   : 1;
  static constexpr Index ColsAtCompileTime = How == Reduce::rows ? 1
                                             : How == Reduce::cols ? A::ColsAtCompileTime
                                                                   : 1;

  explicit Reduction(A a) : UnaryChildren<A>{std::move(a)} {
    if (Mean && count() == 0)
      throw_shape(name(), "mean over an empty dimension (" +
                              shape_string(this->a_.rows(), this->a_.cols()) + ")");
  }
  Index rows() const { return How == Reduce::rows ? this->a_.rows() : 1; }
  Index cols() const { return How == Reduce::cols ? this->a_.cols() : 1; }

  void compute() {
    const auto x = this->a_.value();
    auto y = this->out();
    if constexpr (How == Reduce::all) {
      y(0, 0) = x.sum() * scale();
    } else if constexpr (How == Reduce::rows) {
      y = x.rowwise().sum() * scale();
    } else {  // accumulate whole rows: the input is row-major
      y.setZero();
      for (Index i = 0; i < this->a_.rows(); ++i) y += x.row(i);
      y *= scale();
    }
  }
  void propagate() {
    if (!this->a_.requires_grad()) return;
    const Index r = this->a_.rows(), c = this->a_.cols();
    const auto g = this->out_grad();
    if constexpr (How == Reduce::all) {
      this->a_.backward(
          Eigen::Array<Scalar, A::RowsAtCompileTime, A::ColsAtCompileTime,
                       storage_order<A::RowsAtCompileTime, A::ColsAtCompileTime>>::
              Constant(r, c, g(0, 0) * scale()));
    } else if constexpr (How == Reduce::rows) {  // replicate a Map only: Eigen would copy
      this->a_.backward(g.replicate(1, c) * scale());  // an expression into a heap temporary
    } else {
      this->a_.backward(g.replicate(r, 1) * scale());
    }
  }

 private:
  Index count() const {
    return How == Reduce::all    ? this->a_.rows() * this->a_.cols()
           : How == Reduce::rows ? this->a_.cols()
                                 : this->a_.rows();
  }
  Scalar scale() const { return Mean ? Scalar(1) / Scalar(count()) : Scalar(1); }
  static const char* name() {
    return How == Reduce::all    ? "odm::ad::mean"
           : How == Reduce::rows ? "odm::ad::rowwise_mean"
                                 : "odm::ad::colwise_mean";
  }
};

template <Operand A>
auto sum(A&& a) {
  return Reduction<expr_t<A>, Reduce::all, false>(to_expr(std::forward<A>(a)));
}
template <Operand A>
auto mean(A&& a) {
  return Reduction<expr_t<A>, Reduce::all, true>(to_expr(std::forward<A>(a)));
}
template <Operand A>
auto rowwise_sum(A&& a) {
  return Reduction<expr_t<A>, Reduce::rows, false>(to_expr(std::forward<A>(a)));
}
template <Operand A>
auto rowwise_mean(A&& a) {
  return Reduction<expr_t<A>, Reduce::rows, true>(to_expr(std::forward<A>(a)));
}
template <Operand A>
auto colwise_sum(A&& a) {
  return Reduction<expr_t<A>, Reduce::cols, false>(to_expr(std::forward<A>(a)));
}
template <Operand A>
auto colwise_mean(A&& a) {
  return Reduction<expr_t<A>, Reduce::cols, true>(to_expr(std::forward<A>(a)));
}

}  // namespace odm::ad
