// Cheap elementwise nodes, all lazy: add, sub, neg, mul, scale, shift, relu, square, clamp, min,
// max. Their values fuse into whatever consumes them, and so do their adjoints.
//
// Derivatives (g is the adjoint of the node's value):
//   a + b: (g, g)    a - b: (g, -g)    a * b: (g b, g a)    s a: s g    a + s: g
//   relu a: g [a > 0]    a^2: 2 a g    clamp(a, lo, hi): g [lo <= a <= hi] (as PyTorch)
//   min(a, b): g to the smaller operand, g/2 to each on a tie (as PyTorch); max likewise.
#pragma once

#include <utility>

#include "odm/ad/functors.hpp"
#include "odm/ad/graph.hpp"

namespace odm::ad {

// Shape of two operands that must match exactly.
template <class A, class B>
struct SameShape {
  static_assert(dims_compatible(A::RowsAtCompileTime, B::RowsAtCompileTime) &&
                    dims_compatible(A::ColsAtCompileTime, B::ColsAtCompileTime),
                "odm::ad: elementwise operands have different compile-time shapes");
  static constexpr Index rows = merge_dims(A::RowsAtCompileTime, B::RowsAtCompileTime);
  static constexpr Index cols = merge_dims(A::ColsAtCompileTime, B::ColsAtCompileTime);
};

// One lazy binary node: Op supplies name, value(a, b), and the two partial adjoints.
template <class Op, class A, class B>
class Binary : public LazyNode<Binary<Op, A, B>>, public BinaryChildren<A, B> {
 public:
  using Scalar = typename A::Scalar;
  static_assert(std::is_same_v<Scalar, typename B::Scalar>, "odm::ad: operand scalars differ");
  static constexpr Index RowsAtCompileTime = SameShape<A, B>::rows;
  static constexpr Index ColsAtCompileTime = SameShape<A, B>::cols;

  Binary(A a, B b) : BinaryChildren<A, B>{std::move(a), std::move(b)} {
    detail::check_same_shape(Op::name, this->a_.rows(), this->a_.cols(), this->b_.rows(),
                             this->b_.cols());
  }
  Index rows() const { return this->a_.rows(); }
  Index cols() const { return this->a_.cols(); }
  auto value() const { return Op::value(this->a_.value(), this->b_.value()); }
  template <class G>
  void backward(const G& g) {
    if (this->a_.requires_grad()) this->a_.backward(Op::grad_a(g, this->a_.value(), this->b_.value()));
    if (this->b_.requires_grad()) this->b_.backward(Op::grad_b(g, this->a_.value(), this->b_.value()));
  }
};

// One lazy unary node: Op holds its constants and supplies name, value(a), grad(g, a).
template <class Op, class A>
class Unary : public LazyNode<Unary<Op, A>>, public UnaryChildren<A> {
 public:
  using Scalar = typename A::Scalar;
  static constexpr Index RowsAtCompileTime = A::RowsAtCompileTime;
  static constexpr Index ColsAtCompileTime = A::ColsAtCompileTime;

  Unary(A a, Op op) : UnaryChildren<A>{std::move(a)}, op_(op) {}
  Index rows() const { return this->a_.rows(); }
  Index cols() const { return this->a_.cols(); }
  auto value() const { return op_.value(this->a_.value()); }
  template <class G>
  void backward(const G& g) {
    if (this->a_.requires_grad()) this->a_.backward(op_.grad(g, this->a_.value()));
  }

 private:
  Op op_;
};

namespace ops {
struct AddOp {
  static constexpr const char* name = "odm::ad::add";
  static auto value(const auto& a, const auto& b) { return a + b; }
  static const auto& grad_a(const auto& g, const auto&, const auto&) { return g; }
  static const auto& grad_b(const auto& g, const auto&, const auto&) { return g; }
};
struct SubOp {
  static constexpr const char* name = "odm::ad::sub";
  static auto value(const auto& a, const auto& b) { return a - b; }
  static const auto& grad_a(const auto& g, const auto&, const auto&) { return g; }
  static auto grad_b(const auto& g, const auto&, const auto&) { return -g; }
};
struct MulOp {
  static constexpr const char* name = "odm::ad::mul";
  static auto value(const auto& a, const auto& b) { return a * b; }
  static auto grad_a(const auto& g, const auto&, const auto& b) { return g * b; }
  static auto grad_b(const auto& g, const auto& a, const auto&) { return g * a; }
};
struct MinOp {
  static constexpr const char* name = "odm::ad::min";
  static auto value(const auto& a, const auto& b) { return a.min(b); }
  template <class G, class A, class B>
  static auto grad_a(const G& g, const A& a, const B& b) {
    return g.binaryExpr(a - b, fn::smaller_share<typename G::Scalar>());
  }
  template <class G, class A, class B>
  static auto grad_b(const G& g, const A& a, const B& b) {
    return g.binaryExpr(b - a, fn::smaller_share<typename G::Scalar>());
  }
};
struct MaxOp {
  static constexpr const char* name = "odm::ad::max";
  static auto value(const auto& a, const auto& b) { return a.max(b); }
  template <class G, class A, class B>
  static auto grad_a(const G& g, const A& a, const B& b) {
    return g.binaryExpr(b - a, fn::smaller_share<typename G::Scalar>());
  }
  template <class G, class A, class B>
  static auto grad_b(const G& g, const A& a, const B& b) {
    return g.binaryExpr(a - b, fn::smaller_share<typename G::Scalar>());
  }
};

template <class S>
struct ScaleOp {
  S s;
  auto value(const auto& a) const { return a * s; }
  auto grad(const auto& g, const auto&) const { return g * s; }
};
template <class S>
struct ShiftOp {
  S s;
  auto value(const auto& a) const { return a + s; }
  const auto& grad(const auto& g, const auto&) const { return g; }
};
template <class S>
struct ReluOp {
  auto value(const auto& a) const { return a.max(S(0)); }
  auto grad(const auto& g, const auto& a) const { return g.binaryExpr(a, fn::where_positive<S>()); }
};
template <class S>
struct SquareOp {
  auto value(const auto& a) const { return a.square(); }
  auto grad(const auto& g, const auto& a) const { return S(2) * g * a; }
};
template <class S>
struct ClampOp {
  S lo, hi;
  auto value(const auto& a) const { return a.max(lo).min(hi); }
  auto grad(const auto& g, const auto& a) const {
    return g.binaryExpr(a, fn::where_between<S>{lo, hi});
  }
};
}  // namespace ops

template <Operand A, Operand B>
  requires SameScalar<A, B>
auto operator+(A&& a, B&& b) {
  return Binary<ops::AddOp, expr_t<A>, expr_t<B>>(to_expr(std::forward<A>(a)),
                                                  to_expr(std::forward<B>(b)));
}
template <Operand A, Operand B>
  requires SameScalar<A, B>
auto operator-(A&& a, B&& b) {
  return Binary<ops::SubOp, expr_t<A>, expr_t<B>>(to_expr(std::forward<A>(a)),
                                                  to_expr(std::forward<B>(b)));
}
// Elementwise product (matmul() is the matrix product).
template <Operand A, Operand B>
  requires SameScalar<A, B>
auto mul(A&& a, B&& b) {
  return Binary<ops::MulOp, expr_t<A>, expr_t<B>>(to_expr(std::forward<A>(a)),
                                                  to_expr(std::forward<B>(b)));
}
template <Operand A, Operand B>
  requires SameScalar<A, B>
auto min(A&& a, B&& b) {
  return Binary<ops::MinOp, expr_t<A>, expr_t<B>>(to_expr(std::forward<A>(a)),
                                                  to_expr(std::forward<B>(b)));
}
template <Operand A, Operand B>
  requires SameScalar<A, B>
auto max(A&& a, B&& b) {
  return Binary<ops::MaxOp, expr_t<A>, expr_t<B>>(to_expr(std::forward<A>(a)),
                                                  to_expr(std::forward<B>(b)));
}

template <Operand A>
auto operator*(A&& a, scalar_of<A> s) {
  return Unary<ops::ScaleOp<scalar_of<A>>, expr_t<A>>(to_expr(std::forward<A>(a)), {s});
}
template <Operand A>
auto operator*(scalar_of<A> s, A&& a) {
  return std::forward<A>(a) * s;
}
template <Operand A>
auto operator/(A&& a, scalar_of<A> s) {
  return std::forward<A>(a) * (scalar_of<A>(1) / s);
}
template <Operand A>
auto operator-(A&& a) {
  return std::forward<A>(a) * scalar_of<A>(-1);
}
template <Operand A>
auto operator+(A&& a, scalar_of<A> s) {
  return Unary<ops::ShiftOp<scalar_of<A>>, expr_t<A>>(to_expr(std::forward<A>(a)), {s});
}
template <Operand A>
auto operator+(scalar_of<A> s, A&& a) {
  return std::forward<A>(a) + s;
}
template <Operand A>
auto operator-(A&& a, scalar_of<A> s) {
  return std::forward<A>(a) + (-s);
}
template <Operand A>
auto operator-(scalar_of<A> s, A&& a) {
  return -std::forward<A>(a) + s;
}

template <Operand A>
auto relu(A&& a) {
  return Unary<ops::ReluOp<scalar_of<A>>, expr_t<A>>(to_expr(std::forward<A>(a)), {});
}
template <Operand A>
auto square(A&& a) {
  return Unary<ops::SquareOp<scalar_of<A>>, expr_t<A>>(to_expr(std::forward<A>(a)), {});
}
template <Operand A>
auto clamp(A&& a, scalar_of<A> lo, scalar_of<A> hi) {
  if (!(lo <= hi)) throw ValueError("odm::ad::clamp: lower bound exceeds upper bound (or is NaN)");
  return Unary<ops::ClampOp<scalar_of<A>>, expr_t<A>>(to_expr(std::forward<A>(a)), {lo, hi});
}

}  // namespace odm::ad
