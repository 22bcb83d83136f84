// exp, log, tanh, sigmoid: stored nodes. Each keeps its value because its derivative is cheapest
// from it (exp: y, tanh: 1 - y^2, sigmoid: y (1 - y)), and recomputing a transcendental in the
// backward pass would cost more than the memory. Eigen vectorizes all four for float.
#pragma once

#include <utility>

#include "odm/ad/graph.hpp"

namespace odm::ad {

template <class Op, class A>
class StoredUnary : public StoredNode<StoredUnary<Op, A>, typename A::Scalar>,
                    public UnaryChildren<A> {
 public:
  using Scalar = typename A::Scalar;
  static constexpr Index RowsAtCompileTime = A::RowsAtCompileTime;
  static constexpr Index ColsAtCompileTime = A::ColsAtCompileTime;

  explicit StoredUnary(A a) : UnaryChildren<A>{std::move(a)} {}
  Index rows() const { return this->a_.rows(); }
  Index cols() const { return this->a_.cols(); }
  void compute() { this->out() = Op::value(this->a_.value()); }
  void propagate() {
    if (this->a_.requires_grad())
      this->a_.backward(Op::grad(this->out_grad(), this->a_.value(), this->value()));
  }
};

namespace ops {
struct ExpOp {
  static auto value(const auto& a) { return a.exp(); }
  static auto grad(const auto& g, const auto&, const auto& y) { return g * y; }
};
struct LogOp {
  static auto value(const auto& a) { return a.log(); }
  static auto grad(const auto& g, const auto& a, const auto&) { return g / a; }
};
struct TanhOp {
  static auto value(const auto& a) { return a.tanh(); }
  template <class G, class A, class Y>
  static auto grad(const G& g, const A&, const Y& y) {
    using S = typename G::Scalar;
    return g * (S(1) - y.square());
  }
};
struct SigmoidOp {
  static auto value(const auto& a) { return a.logistic(); }
  template <class G, class A, class Y>
  static auto grad(const G& g, const A&, const Y& y) {
    using S = typename G::Scalar;
    return g * y * (S(1) - y);
  }
};
}  // namespace ops

template <Operand A>
auto exp(A&& a) {
  return StoredUnary<ops::ExpOp, expr_t<A>>(to_expr(std::forward<A>(a)));
}
template <Operand A>
auto log(A&& a) {
  return StoredUnary<ops::LogOp, expr_t<A>>(to_expr(std::forward<A>(a)));
}
template <Operand A>
auto tanh(A&& a) {
  return StoredUnary<ops::TanhOp, expr_t<A>>(to_expr(std::forward<A>(a)));
}
template <Operand A>
auto sigmoid(A&& a) {
  return StoredUnary<ops::SigmoidOp, expr_t<A>>(to_expr(std::forward<A>(a)));
}

}  // namespace odm::ad
