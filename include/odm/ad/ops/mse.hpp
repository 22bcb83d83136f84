// mse(pred, target) and masked_mse(pred, target, keep): the mean of (pred - target)^2 over the
// kept entries, as a 1 x 1 value. With nothing kept the loss is 0 and so is its gradient (an
// all-padding batch must not produce NaN). Masked entries never reach the result or the
// gradient, even when they hold NaN.
//
//   L = sum_kept (p - t)^2 / n,   dp = 2 (p - t) g / n,   dt = -dp
#pragma once

#include <optional>
#include <utility>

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

  void compute() {
    const auto d = this->a_.value() - this->b_.value();
    Scalar total;
    if (keep_) {
      const auto keep = keep_->values();
      count_ = keep.count();
      total = keep.select(d.square(), Scalar(0)).sum();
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
      const auto keep = keep_->values();
      if (this->a_.requires_grad()) this->a_.backward(keep.select(d * scale, Scalar(0)));
      if (this->b_.requires_grad()) this->b_.backward(keep.select(d * (-scale), Scalar(0)));
    } else {
      if (this->a_.requires_grad()) this->a_.backward(d * scale);
      if (this->b_.requires_grad()) this->b_.backward(d * (-scale));
    }
  }

 private:
  std::optional<Mask> keep_;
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
