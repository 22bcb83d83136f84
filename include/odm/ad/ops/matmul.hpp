// matmul(a, b).
//
// When an operand is transpose(x) (shape.hpp, lazy), matmul passes the transposition to the
// GEMM instead of copying, so matmul(x, transpose(W)) is the Linear layer's x W^T at full speed.
// Operands that are lazy expressions are materialised first (GEMM needs memory).
//
//   C = op(A) op(B):   dA += G op(B)^T  (as op(A) is laid out),   dB += op(A)^T G
#pragma once

#include <utility>

#include "odm/ad/graph.hpp"
#include "odm/ad/ops/shape.hpp"
#include "odm/kernels/gemm.hpp"

namespace odm::ad {

using kernels::Trans;

template <class A, Trans TA, class B, Trans TB>
class MatMul : public StoredNode<MatMul<A, TA, B, TB>, typename A::Scalar>,
               public BinaryChildren<A, B> {
  static constexpr bool ta = TA == Trans::yes, tb = TB == Trans::yes;

 public:
  using Scalar = typename A::Scalar;
  static_assert(std::is_same_v<Scalar, typename B::Scalar>, "odm::ad::matmul: scalars differ");
  static constexpr Index RowsAtCompileTime = ta ? A::ColsAtCompileTime : A::RowsAtCompileTime;
  static constexpr Index ColsAtCompileTime = tb ? B::RowsAtCompileTime : B::ColsAtCompileTime;
  static constexpr Index InnerA = ta ? A::RowsAtCompileTime : A::ColsAtCompileTime;
  static constexpr Index InnerB = tb ? B::ColsAtCompileTime : B::RowsAtCompileTime;
  static_assert(dims_compatible(InnerA, InnerB), "odm::ad::matmul: inner dimensions differ");

  MatMul(A a, B b) : BinaryChildren<A, B>{std::move(a), std::move(b)} {
    if (inner() != (tb ? this->b_.cols() : this->b_.rows()))
      throw_shape_mismatch("odm::ad::matmul", "inner dimensions differ (shapes after transposition)",
                           rows(), inner(), tb ? this->b_.cols() : this->b_.rows(), cols());
  }
  Index rows() const { return ta ? this->a_.cols() : this->a_.rows(); }
  Index cols() const { return tb ? this->b_.rows() : this->b_.cols(); }
  Index inner() const { return ta ? this->a_.rows() : this->a_.cols(); }

  void compute() {
    kernels::gemm<Scalar>(rows(), cols(), inner(), a_data(), this->a_.cols(), TA, b_data(),
                          this->b_.cols(), TB, this->slot_->value, cols(), false);
  }
  void propagate() {
    const Scalar* g = this->slot_->grad;
    const Index M = rows(), N = cols(), K = inner();
    if (this->a_.requires_grad()) {
      Slot<Scalar>& da = *this->a_.slot();
      const bool add = begin_write(da);
      if (!ta)  // dA (M x K) = G (M x N) op(B)^T
        kernels::gemm<Scalar>(M, K, N, g, N, Trans::no, b_data(), this->b_.cols(), flip(TB),
                              da.grad, K, add);
      else  // A is K x M: dA = op(B) G^T
        kernels::gemm<Scalar>(K, M, N, b_data(), this->b_.cols(), TB, g, N, Trans::yes, da.grad,
                              M, add);
      this->a_.propagate();
    }
    if (this->b_.requires_grad()) {
      Slot<Scalar>& db = *this->b_.slot();
      const bool add = begin_write(db);
      if (!tb)  // dB (K x N) = op(A)^T G
        kernels::gemm<Scalar>(K, N, M, a_data(), this->a_.cols(), flip(TA), g, N, Trans::no,
                              db.grad, N, add);
      else  // B is N x K: dB = G^T op(A)
        kernels::gemm<Scalar>(N, K, M, g, N, Trans::yes, a_data(), this->a_.cols(), TA, db.grad,
                              K, add);
      this->b_.propagate();
    }
  }

 private:
  static constexpr Trans flip(Trans t) { return t == Trans::yes ? Trans::no : Trans::yes; }
  const Scalar* a_data() const { return this->a_.slot()->value; }
  const Scalar* b_data() const { return this->b_.slot()->value; }
};

namespace detail {
// matmul operand: a stored node and whether it is transposed.
template <class E>
struct MatmulOperand {
  using type = stored_t<E>;
  static constexpr Trans trans = Trans::no;
  static type make(E e) { return stored(std::move(e)); }
};
template <class E>
struct MatmulOperand<Transpose<E>> {
  using type = stored_t<E>;
  static constexpr Trans trans = Trans::yes;
  static type make(Transpose<E> t) { return stored(std::move(t.child())); }
};
}  // namespace detail

// Matrix product. Either operand may be transpose(x), which costs nothing.
template <Operand A, Operand B>
  requires SameScalar<A, B>
auto matmul(A&& a, B&& b) {
  using OA = detail::MatmulOperand<expr_t<A>>;
  using OB = detail::MatmulOperand<expr_t<B>>;
  return MatMul<typename OA::type, OA::trans, typename OB::type, OB::trans>(
      OA::make(to_expr(std::forward<A>(a))), OB::make(to_expr(std::forward<B>(b))));
}

}  // namespace odm::ad
