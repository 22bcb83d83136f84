// layer_norm(x, gain, bias, eps): each row normalised to zero mean and unit variance (biased, as
// PyTorch), then scaled by gain and shifted by bias (both 1 x C).
//
//   xhat = (x - mu) r,  r = 1 / sqrt(var + eps),  y = xhat * gain + bias
//   dx = r (gy - mean(gy) - xhat mean(gy xhat)),  gy = g * gain
//   dgain = sum over rows of g xhat,  dbias = sum over rows of g
//
// The node keeps mu and r per row (2 scalars a row) and recomputes xhat in backward from x, which
// is stored anyway; keeping xhat would double the memory traffic for no saving.
#pragma once

#include <cmath>
#include <utility>

#include "odm/ad/graph.hpp"

namespace odm::ad {

template <class X, class G, class B>
class LayerNorm : public StoredNode<LayerNorm<X, G, B>, typename X::Scalar> {
 public:
  using Scalar = typename X::Scalar;
  static constexpr Index RowsAtCompileTime = X::RowsAtCompileTime;
  static constexpr Index ColsAtCompileTime = X::ColsAtCompileTime;
  static_assert(dims_compatible(G::RowsAtCompileTime, 1) && dims_compatible(B::RowsAtCompileTime, 1),
                "odm::ad::layer_norm: gain and bias must be single rows");
  static_assert(dims_compatible(G::ColsAtCompileTime, X::ColsAtCompileTime) &&
                    dims_compatible(B::ColsAtCompileTime, X::ColsAtCompileTime),
                "odm::ad::layer_norm: gain and bias must have the input's columns");

  LayerNorm(X x, G gain, B bias, Scalar eps)
      : x_(std::move(x)), gain_(std::move(gain)), bias_(std::move(bias)), eps_(eps) {
    if (gain_.rows() != 1 || gain_.cols() != cols())
      throw_shape_mismatch("odm::ad::layer_norm", "gain must be 1 x (input columns)", rows(),
                           cols(), gain_.rows(), gain_.cols());
    if (bias_.rows() != 1 || bias_.cols() != cols())
      throw_shape_mismatch("odm::ad::layer_norm", "bias must be 1 x (input columns)", rows(),
                           cols(), bias_.rows(), bias_.cols());
    if (cols() == 0) throw_shape("odm::ad::layer_norm", "rows of width 0 have no mean");
    if (!(eps > 0)) throw ValueError("odm::ad::layer_norm: eps must be positive");
  }
  Index rows() const { return x_.rows(); }
  Index cols() const { return x_.cols(); }

  void bind_children(Graph<Scalar>& g) {
    x_.bind(g);
    gain_.bind(g);
    bias_.bind(g);
  }
  void forward_children() {
    x_.forward();
    gain_.forward();
    bias_.forward();
  }
  bool children_require_grad() const {
    return x_.requires_grad() || gain_.requires_grad() || bias_.requires_grad();
  }
  void bind_scratch(Graph<Scalar>& g) {
    mean_ = g.scratch(rows());
    rstd_ = g.scratch(rows());
  }

  void compute() {
    const auto x = x_.value();
    const auto gain = gain_.value();
    const auto bias = bias_.value();
    auto y = this->out();
    const Scalar inv_n = Scalar(1) / Scalar(cols());
    for (Index i = 0; i < rows(); ++i) {
      const auto xi = x.row(i);
      const Scalar mu = xi.sum() * inv_n;
      const Scalar var = (xi - mu).square().sum() * inv_n;  // two passes: no cancellation
      const Scalar r = Scalar(1) / std::sqrt(var + eps_);
      mean_[i] = mu;
      rstd_[i] = r;
      y.row(i) = (xi - mu) * r * gain + bias;
    }
  }

  void propagate() {
    const auto x = x_.value();
    const auto gain = gain_.value();
    const auto g = this->out_grad();
    const Scalar inv_n = Scalar(1) / Scalar(cols());
    if (x_.requires_grad()) {
      Slot<Scalar>& s = *x_.slot();
      const bool add = begin_write(s);
      auto dx = grad_of<Scalar, RowsAtCompileTime, ColsAtCompileTime>(s);
      for (Index i = 0; i < rows(); ++i) {
        const auto xhat = (x.row(i) - mean_[i]) * rstd_[i];
        const auto gy = g.row(i) * gain;
        const Scalar m1 = gy.sum() * inv_n;
        const Scalar m2 = (gy * xhat).sum() * inv_n;
        if (add)
          dx.row(i) += rstd_[i] * (gy - m1 - xhat * m2);
        else
          dx.row(i) = rstd_[i] * (gy - m1 - xhat * m2);
      }
      x_.propagate();
    }
    if (gain_.requires_grad()) {
      Slot<Scalar>& s = *gain_.slot();
      auto dg = grad_of<Scalar, 1, ColsAtCompileTime>(s);
      if (!begin_write(s)) dg.setZero();
      for (Index i = 0; i < rows(); ++i) dg += g.row(i) * (x.row(i) - mean_[i]) * rstd_[i];
      gain_.propagate();
    }
    if (bias_.requires_grad()) {
      Slot<Scalar>& s = *bias_.slot();
      auto db = grad_of<Scalar, 1, ColsAtCompileTime>(s);
      if (!begin_write(s)) db.setZero();
      for (Index i = 0; i < rows(); ++i) db += g.row(i);
      bias_.propagate();
    }
  }

 private:
  X x_;
  G gain_;
  B bias_;
  Scalar eps_;
  Scalar* mean_ = nullptr;
  Scalar* rstd_ = nullptr;
};

template <Operand X, Operand G, Operand B>
  requires SameScalar<X, G> && SameScalar<X, B>
auto layer_norm(X&& x, G&& gain, B&& bias, scalar_of<X> eps = scalar_of<X>(1e-5)) {
  return LayerNorm<stored_t<X>, stored_t<G>, stored_t<B>>(
      stored(std::forward<X>(x)), stored(std::forward<G>(gain)), stored(std::forward<B>(bias)),
      eps);
}

}  // namespace odm::ad
