// Row-wise softmax and log-softmax, optionally masked.
//
// An entry is masked when its Mask bit is false or its input is -inf (an additive mask: pass
// x + m with m = 0 or -inf). Masked entries get probability 0; in log_softmax they get 0 rather
// than -inf, so masked sums downstream stay finite. A row with every entry masked gives all
// zeros and a zero gradient, never NaN. Rows subtract their maximum first, so large inputs are
// safe. A Mask with fewer rows than the input repeats: row i uses mask row i % mask.rows(), so one
// T x T causal mask serves every sequence and head stacked in the rows.
//
//   softmax:      y = e^(x - max) / sum,   dx = y (g - sum_j g_j y_j)
//   log_softmax:  y = x - max - log(sum),  dx = g - e^y sum_j g_j   (kept entries; masked: 0)
#pragma once

#include <cmath>
#include <limits>
#include <optional>
#include <utility>

#include "odm/ad/functors.hpp"
#include "odm/ad/graph.hpp"

namespace odm::ad {

template <class A, bool Log>
class Softmax : public StoredNode<Softmax<A, Log>, typename A::Scalar>, public UnaryChildren<A> {
 public:
  using Scalar = typename A::Scalar;
  static constexpr Index RowsAtCompileTime = A::RowsAtCompileTime;
  static constexpr Index ColsAtCompileTime = A::ColsAtCompileTime;

  Softmax(A a, std::optional<Mask> mask) : UnaryChildren<A>{std::move(a)}, mask_(mask) {
    if (mask_ && (mask_->cols() != cols() || mask_->rows() == 0 ||
                  rows() % mask_->rows() != 0))
      throw_shape_mismatch(Log ? "odm::ad::log_softmax" : "odm::ad::softmax",
                           "the mask must have the input's columns and a row count dividing its "
                           "rows",
                           rows(), cols(), mask_->rows(), mask_->cols());
  }
  Index rows() const { return this->a_.rows(); }
  Index cols() const { return this->a_.cols(); }

  void bind_scratch(Graph<Scalar>& g) {
    if (mask_) g.use_data(*mask_, "Mask");
    row_dot_ = g.scratch(rows());
    if constexpr (Log) kept_ = g.scratch(rows() * cols());
  }

  void compute() {
    auto y = this->out();
    y = this->a_.value();  // evaluate the input (fusing a lazy additive mask) once
    constexpr Scalar ninf = -std::numeric_limits<Scalar>::infinity();
    const Index n = cols();
    for (Index i = 0; i < rows(); ++i) {
      auto row = y.row(i);
      if (mask_) {
        const bool* m = mask_->data() + (i % mask_->rows()) * n;
        for (Index j = 0; j < n; ++j)
          if (!m[j]) row(j) = ninf;
      }
      const Scalar mx = n > 0 ? row.maxCoeff() : ninf;
      if (Log) {  // 1 for kept entries, 0 for masked: the backward's vectorized selection
        Scalar* kept = kept_ + i * n;
        for (Index j = 0; j < n; ++j) kept[j] = row(j) != ninf ? Scalar(1) : Scalar(0);
      }
      if (mx == ninf) {  // every entry masked
        row.setZero();
        continue;
      }
      if constexpr (Log) {
        const Scalar lse = std::log((row - mx).exp().sum());
        const ConstArrayMap<Scalar, 1, Dynamic> kept(kept_ + i * n, 1, n);
        row = (row - (mx + lse)).binaryExpr(kept, fn::where_positive<Scalar>());
      } else {
        row = (row - mx).exp();
        row *= Scalar(1) / row.sum();
      }
    }
  }

  void propagate() {
    if (!this->a_.requires_grad()) return;
    const auto y = this->value();
    const auto g = this->out_grad();
    ArrayMap<Scalar, Dynamic, 1> dot(row_dot_, rows(), 1);
    if constexpr (Log) {
      const ConstArrayMap<Scalar, RowsAtCompileTime, ColsAtCompileTime> kept(kept_, rows(), cols());
      const fn::where_positive<Scalar> where_kept;
      dot = g.binaryExpr(kept, where_kept).rowwise().sum();
      this->a_.backward((g - y.exp() * dot.replicate(1, cols())).binaryExpr(kept, where_kept));
    } else {
      dot = (g * y).rowwise().sum();
      this->a_.backward(y * (g - dot.replicate(1, cols())));
    }
  }

 private:
  std::optional<Mask> mask_;
  Scalar* row_dot_ = nullptr;
  Scalar* kept_ = nullptr;
};

template <Operand A>
auto softmax(A&& a) {
  return Softmax<expr_t<A>, false>(to_expr(std::forward<A>(a)), std::nullopt);
}
template <Operand A>
auto softmax(A&& a, const Mask& keep) {
  return Softmax<expr_t<A>, false>(to_expr(std::forward<A>(a)), keep);
}
template <Operand A>
auto log_softmax(A&& a) {
  return Softmax<expr_t<A>, true>(to_expr(std::forward<A>(a)), std::nullopt);
}
template <Operand A>
auto log_softmax(A&& a, const Mask& keep) {
  return Softmax<expr_t<A>, true>(to_expr(std::forward<A>(a)), keep);
}

}  // namespace odm::ad
