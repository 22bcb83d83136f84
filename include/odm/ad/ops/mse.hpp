// mse(pred, target) and masked_mse(pred, target, keep): the mean of (pred - target)^2 over the
// kept entries, as a 1 x 1 value. With nothing kept the loss is 0 and so is its gradient (an
// all-padding batch must not produce NaN). Masked entries never reach the result or the
// gradient, even when they hold NaN.
//
//   L = sum_kept (p - t)^2 / n,   dp = 2 (p - t) g / n,   dt = -dp
#pragma once

#include <optional>
#include <utility>

#include "odm/ad/functors.hpp"
#include "odm/ad/graph.hpp"

namespace odm::ad {

template <class P, class T>
class MaskedMse : public StoredNode<MaskedMse<P, T>, typename P::Scalar>,
                  public BinaryChildren<P, T> {
 public:
  using Scalar = typename P::Scalar;
  static constexpr Index RowsAtCompileTime = 1, ColsAtCompileTime = 1;
  static_assert(dims_compatible(P::RowsAtCompileTime, T::RowsAtCompileTime) &&
                    dims_compatible(P::ColsAtCompileTime, T::ColsAtCompileTime),
                "odm::ad::mse: prediction and target shapes differ");

  MaskedMse(P p, T t, std::optional<Mask> keep)
      : BinaryChildren<P, T>{std::move(p), std::move(t)}, keep_(keep) {
    detail::check_same_shape("odm::ad::mse", this->a_.rows(), this->a_.cols(), this->b_.rows(),
                             this->b_.cols());
    if (keep_ && (keep_->rows() != this->a_.rows() || keep_->cols() != this->a_.cols()))
      throw_shape_mismatch("odm::ad::masked_mse", "the mask must have the prediction's shape",
                           this->a_.rows(), this->a_.cols(), keep_->rows(), keep_->cols());
  }
  Index rows() const { return 1; }
  Index cols() const { return 1; }
  void bind_scratch(Graph<Scalar>& g) {
    if (!keep_) return;
    g.use_data(*keep_, "Mask");
    weight_ = g.scratch(keep_->rows() * keep_->cols());
  }

  void compute() {
    const auto d = this->a_.value() - this->b_.value();
    Scalar total;
    if (keep_) {  // the mask as 0/1 weights, for vectorized selection
      const Index n = keep_->rows() * keep_->cols();
      count_ = 0;
      for (Index i = 0; i < n; ++i) {
        const bool k = keep_->data()[i];
        weight_[i] = k ? Scalar(1) : Scalar(0);
        count_ += k;
      }
      total = d.square().binaryExpr(weights(), fn::where_positive<Scalar>()).sum();
    } else {
      count_ = this->a_.rows() * this->a_.cols();
      total = d.square().sum();
    }
    this->out()(0, 0) = count_ > 0 ? total / Scalar(count_) : Scalar(0);
  }
  void propagate() {
    const Scalar scale = count_ > 0 ? Scalar(2) * this->out_grad()(0, 0) / Scalar(count_) : Scalar(0);
    const auto d = this->a_.value() - this->b_.value();
    if (keep_) {
      const fn::where_positive<Scalar> kept;
      if (this->a_.requires_grad()) this->a_.backward((d * scale).binaryExpr(weights(), kept));
      if (this->b_.requires_grad()) this->b_.backward((d * (-scale)).binaryExpr(weights(), kept));
    } else {
      if (this->a_.requires_grad()) this->a_.backward(d * scale);
      if (this->b_.requires_grad()) this->b_.backward(d * (-scale));
    }
  }

 private:
  ConstArrayMap<Scalar, P::RowsAtCompileTime, P::ColsAtCompileTime> weights() const {
    return {weight_, keep_->rows(), keep_->cols()};
  }
  std::optional<Mask> keep_;
  Scalar* weight_ = nullptr;
  Index count_ = 0;
};

template <Operand P, Operand T>
  requires SameScalar<P, T>
auto mse(P&& pred, T&& target) {
  return MaskedMse<expr_t<P>, expr_t<T>>(to_expr(std::forward<P>(pred)),
                                         to_expr(std::forward<T>(target)), std::nullopt);
}
template <Operand P, Operand T>
  requires SameScalar<P, T>
auto masked_mse(P&& pred, T&& target, const Mask& keep) {
  return MaskedMse<expr_t<P>, expr_t<T>>(to_expr(std::forward<P>(pred)),
                                         to_expr(std::forward<T>(target)), keep);
}

}  // namespace odm::ad
