// Diagonal Gaussian policy terms, one value per row (per sample), summed over kept dimensions:
//
//   gaussian_log_prob(mu, log_std, x)   sum_j -z^2/2 - s_j - log(2 pi)/2,   z = (x - mu) / e^s
//       d mu = g z / sigma,  d x = -g z / sigma,  d s = g (z^2 - 1)
//   gaussian_entropy(log_std)           sum_j s_j + (1 + log(2 pi)) / 2,    d s = g
//   gaussian_kl(mu1, s1, mu2, s2)       KL(N1 || N2) = sum_j s2 - s1 + (v1 + (mu1 - mu2)^2) / (2 v2) - 1/2
//       d mu1 = g (mu1 - mu2) / v2 = -d mu2,  d s1 = g (v1 / v2 - 1),
//       d s2 = g (1 - (v1 + (mu1 - mu2)^2) / v2),   v = e^(2 s)
//
// log_std may be one row (a learnable, state-independent log-std shared by every sample) or one
// row per sample; a one-row operand receives the sum of its rows' gradients. An optional Mask
// keeps action dimensions (padded joints of smaller bodies are false); it may have one row or a
// row count dividing the sample count, and row i uses mask row i % rows.
#pragma once

#include <algorithm>
#include <cmath>
#include <numbers>
#include <optional>
#include <utility>

#include "odm/ad/functors.hpp"
#include "odm/ad/graph.hpp"

namespace odm::ad {

namespace detail {

inline void check_rows_broadcast(const char* op, const char* what, Index rows, Index cols,
                                 Index r, Index c) {
  if (c != cols || (r != 1 && r != rows))
    throw_shape_mismatch(op, what, rows, cols, r, c);
}
inline void check_mask(const char* op, const std::optional<Mask>& m, Index rows, Index cols) {
  if (m && (m->cols() != cols || m->rows() == 0 || rows % m->rows() != 0))
    throw_shape_mismatch(op, "the mask must have the action columns and a row count dividing "
                             "the rows", rows, cols, m->rows(), m->cols());
}

// Row i of an operand that has either one row or one per sample.
template <class M>
auto row_of(const M& m, Index i) {
  return m.row(m.rows() == 1 ? 0 : i);
}

// Writes per-sample gradient rows into a stored operand's adjoint, summing them when the operand
// is a single broadcast row.
template <class S>
class RowSink {
 public:
  RowSink(Slot<S>& slot, Index samples)
      : slot_(slot), broadcast_(slot.rows == 1 && samples != 1), add_(begin_write(slot)) {
    if (broadcast_ && !add_) grad_of(slot_).setZero();
    if (broadcast_) add_ = true;
  }
  template <class E>
  void put(Index i, const E& e) {
    auto row = grad_of(slot_).row(broadcast_ ? 0 : i);
    if (add_)
      row += e;
    else
      row = e;
  }

 private:
  Slot<S>& slot_;
  bool broadcast_;
  bool add_;
};

// The kept-dimension weights (1 or 0) of each sample row. snapshot() copies the mask at forward,
// so backward uses what forward used even if the caller refills the mask in between.
template <class S>
class KeepRow {
 public:
  explicit KeepRow(std::optional<Mask> mask) : mask_(mask) {}
  void bind(Graph<S>& g, Index cols) {
    cols_ = cols;
    rows_ = mask_ ? mask_->rows() : 1;
    if (mask_) g.use_data(*mask_, "Mask");
    data_ = g.scratch(rows_ * cols);
    std::fill(data_, data_ + rows_ * cols, S(1));
  }
  void snapshot() {
    if (!mask_) return;
    const bool* m = mask_->data();
    for (Index k = 0; k < rows_ * cols_; ++k) data_[k] = m[k] ? S(1) : S(0);
  }
  Eigen::Map<const Eigen::Array<S, 1, Dynamic>> operator()(Index i) const {
    return {data_ + (i % rows_) * cols_, cols_};
  }
  const std::optional<Mask>& mask() const { return mask_; }

  // e with the masked dimensions of row i set to 0 (a selection: NaN there does not leak).
  template <class E>
  auto kept(Index i, const E& e) const {
    return e.binaryExpr((*this)(i), fn::where_positive<S>());
  }

 private:
  std::optional<Mask> mask_;
  S* data_ = nullptr;
  Index rows_ = 1, cols_ = 0;
};

}  // namespace detail

template <class M, class L, class X>
class GaussianLogProb : public StoredNode<GaussianLogProb<M, L, X>, typename M::Scalar> {
 public:
  using Scalar = typename M::Scalar;
  static constexpr Index RowsAtCompileTime = M::RowsAtCompileTime, ColsAtCompileTime = 1;

  GaussianLogProb(M mu, L log_std, X x, std::optional<Mask> keep)
      : mu_(std::move(mu)), ls_(std::move(log_std)), x_(std::move(x)), keep_(keep) {
    const char* op = "odm::ad::gaussian_log_prob";
    detail::check_same_shape(op, mu_.rows(), mu_.cols(), x_.rows(), x_.cols());
    detail::check_rows_broadcast(op, "log_std must have one row or one per sample", mu_.rows(),
                                 mu_.cols(), ls_.rows(), ls_.cols());
    detail::check_mask(op, keep_.mask(), mu_.rows(), mu_.cols());
  }
  Index rows() const { return mu_.rows(); }
  Index cols() const { return 1; }
  void bind_children(Graph<Scalar>& g) { mu_.bind(g), ls_.bind(g), x_.bind(g); }
  void forward_children() { mu_.forward(), ls_.forward(), x_.forward(); }
  bool children_require_grad() const {
    return mu_.requires_grad() || ls_.requires_grad() || x_.requires_grad();
  }
  void bind_scratch(Graph<Scalar>& g) { keep_.bind(g, mu_.cols()); }

  void compute() {
    keep_.snapshot();
    const auto mu = mu_.value();
    const auto ls = ls_.value();
    const auto x = x_.value();
    auto y = this->out();
    const Scalar half_log_2pi = Scalar(0.5 * std::log(2 * std::numbers::pi));
    for (Index i = 0; i < rows(); ++i) {
      const auto s = detail::row_of(ls, i);
      const auto z = (x.row(i) - mu.row(i)) * (-s).exp();
      y(i, 0) = keep_.kept(i, Scalar(-0.5) * z.square() - s - half_log_2pi).sum();
    }
  }
  void propagate() {
    const auto mu = mu_.value();
    const auto ls = ls_.value();
    const auto x = x_.value();
    const auto g = this->out_grad();
    std::optional<detail::RowSink<Scalar>> dmu, dls, dx;
    if (mu_.requires_grad()) dmu.emplace(*mu_.slot(), rows());
    if (ls_.requires_grad()) dls.emplace(*ls_.slot(), rows());
    if (x_.requires_grad()) dx.emplace(*x_.slot(), rows());
    for (Index i = 0; i < rows(); ++i) {
      const auto inv_sigma = (-detail::row_of(ls, i)).exp();
      const auto z = (x.row(i) - mu.row(i)) * inv_sigma;
      const Scalar gi = g(i, 0);
      if (dmu) dmu->put(i, keep_.kept(i, gi * z * inv_sigma));
      if (dx) dx->put(i, keep_.kept(i, -gi * z * inv_sigma));
      if (dls) dls->put(i, keep_.kept(i, gi * (z.square() - Scalar(1))));
    }
    if (dmu) mu_.propagate();
    if (dls) ls_.propagate();
    if (dx) x_.propagate();
  }

 private:
  M mu_;
  L ls_;
  X x_;
  detail::KeepRow<Scalar> keep_;
};

template <class L>
class GaussianEntropy : public StoredNode<GaussianEntropy<L>, typename L::Scalar>,
                        public UnaryChildren<L> {
 public:
  using Scalar = typename L::Scalar;
  static constexpr Index RowsAtCompileTime = Dynamic, ColsAtCompileTime = 1;

  GaussianEntropy(L log_std, std::optional<Mask> keep)
      : UnaryChildren<L>{std::move(log_std)}, keep_(keep) {
    // One value per sample: log_std's rows, or the mask's when log_std is one shared row.
    detail::check_mask("odm::ad::gaussian_entropy", keep, rows(), this->a_.cols());
  }
  Index rows() const {
    return this->a_.rows() == 1 && keep_.mask() ? keep_.mask()->rows() : this->a_.rows();
  }
  Index cols() const { return 1; }
  void bind_scratch(Graph<Scalar>& g) { keep_.bind(g, this->a_.cols()); }

  void compute() {
    keep_.snapshot();
    const auto ls = this->a_.value();
    auto y = this->out();
    const Scalar c = Scalar(0.5 * (1 + std::log(2 * std::numbers::pi)));
    for (Index i = 0; i < rows(); ++i) {
      y(i, 0) = keep_.kept(i, detail::row_of(ls, i) + c).sum();
    }
  }
  void propagate() {
    if (!this->a_.requires_grad()) return;
    detail::RowSink<Scalar> d(*this->a_.slot(), rows());
    const auto g = this->out_grad();
    for (Index i = 0; i < rows(); ++i)
      d.put(i, keep_(i) * g(i, 0));
    this->a_.propagate();
  }

 private:
  detail::KeepRow<Scalar> keep_;
};

template <class M1, class L1, class M2, class L2>
class GaussianKl : public StoredNode<GaussianKl<M1, L1, M2, L2>, typename M1::Scalar> {
 public:
  using Scalar = typename M1::Scalar;
  static constexpr Index RowsAtCompileTime = M1::RowsAtCompileTime, ColsAtCompileTime = 1;

  GaussianKl(M1 mu1, L1 ls1, M2 mu2, L2 ls2, std::optional<Mask> keep)
      : mu1_(std::move(mu1)), ls1_(std::move(ls1)), mu2_(std::move(mu2)), ls2_(std::move(ls2)),
        keep_(keep) {
    const char* op = "odm::ad::gaussian_kl";
    detail::check_same_shape(op, mu1_.rows(), mu1_.cols(), mu2_.rows(), mu2_.cols());
    detail::check_rows_broadcast(op, "log_std (first) must have one row or one per sample",
                                 mu1_.rows(), mu1_.cols(), ls1_.rows(), ls1_.cols());
    detail::check_rows_broadcast(op, "log_std (second) must have one row or one per sample",
                                 mu1_.rows(), mu1_.cols(), ls2_.rows(), ls2_.cols());
    detail::check_mask(op, keep_.mask(), mu1_.rows(), mu1_.cols());
  }
  Index rows() const { return mu1_.rows(); }
  Index cols() const { return 1; }
  void bind_children(Graph<Scalar>& g) { mu1_.bind(g), ls1_.bind(g), mu2_.bind(g), ls2_.bind(g); }
  void forward_children() { mu1_.forward(), ls1_.forward(), mu2_.forward(), ls2_.forward(); }
  bool children_require_grad() const {
    return mu1_.requires_grad() || ls1_.requires_grad() || mu2_.requires_grad() ||
           ls2_.requires_grad();
  }
  void bind_scratch(Graph<Scalar>& g) { keep_.bind(g, mu1_.cols()); }

  void compute() {
    keep_.snapshot();
    const auto mu1 = mu1_.value(), mu2 = mu2_.value();
    const auto ls1 = ls1_.value(), ls2 = ls2_.value();
    auto y = this->out();
    for (Index i = 0; i < rows(); ++i) {
      const auto s1 = detail::row_of(ls1, i), s2 = detail::row_of(ls2, i);
      const auto d = mu1.row(i) - mu2.row(i);
      const auto kl = s2 - s1 + ((Scalar(2) * s1).exp() + d.square()) * (Scalar(-2) * s2).exp() *
                                    Scalar(0.5) -
                      Scalar(0.5);
      y(i, 0) = keep_.kept(i, kl).sum();
    }
  }
  void propagate() {
    const auto mu1 = mu1_.value(), mu2 = mu2_.value();
    const auto ls1 = ls1_.value(), ls2 = ls2_.value();
    const auto g = this->out_grad();
    std::optional<detail::RowSink<Scalar>> dmu1, dls1, dmu2, dls2;
    if (mu1_.requires_grad()) dmu1.emplace(*mu1_.slot(), rows());
    if (ls1_.requires_grad()) dls1.emplace(*ls1_.slot(), rows());
    if (mu2_.requires_grad()) dmu2.emplace(*mu2_.slot(), rows());
    if (ls2_.requires_grad()) dls2.emplace(*ls2_.slot(), rows());
    for (Index i = 0; i < rows(); ++i) {
      const auto s1 = detail::row_of(ls1, i), s2 = detail::row_of(ls2, i);
      const auto d = mu1.row(i) - mu2.row(i);
      const auto inv_v2 = (Scalar(-2) * s2).exp();
      const auto v1 = (Scalar(2) * s1).exp();
      const Scalar gi = g(i, 0);
      if (dmu1) dmu1->put(i, keep_.kept(i, gi * d * inv_v2));
      if (dmu2) dmu2->put(i, keep_.kept(i, -gi * d * inv_v2));
      if (dls1) dls1->put(i, keep_.kept(i, gi * (v1 * inv_v2 - Scalar(1))));
      if (dls2) dls2->put(i, keep_.kept(i, gi * (Scalar(1) - (v1 + d.square()) * inv_v2)));
    }
    if (dmu1) mu1_.propagate();
    if (dls1) ls1_.propagate();
    if (dmu2) mu2_.propagate();
    if (dls2) ls2_.propagate();
  }

 private:
  M1 mu1_;
  L1 ls1_;
  M2 mu2_;
  L2 ls2_;
  detail::KeepRow<Scalar> keep_;
};

template <Operand M, Operand L, Operand X>
auto gaussian_log_prob(M&& mu, L&& log_std, X&& x) {
  return GaussianLogProb<stored_t<M>, stored_t<L>, stored_t<X>>(
      stored(std::forward<M>(mu)), stored(std::forward<L>(log_std)), stored(std::forward<X>(x)),
      std::nullopt);
}
template <Operand M, Operand L, Operand X>
auto gaussian_log_prob(M&& mu, L&& log_std, X&& x, const Mask& keep) {
  return GaussianLogProb<stored_t<M>, stored_t<L>, stored_t<X>>(
      stored(std::forward<M>(mu)), stored(std::forward<L>(log_std)), stored(std::forward<X>(x)),
      keep);
}
template <Operand L>
auto gaussian_entropy(L&& log_std) {
  return GaussianEntropy<stored_t<L>>(stored(std::forward<L>(log_std)), std::nullopt);
}
template <Operand L>
auto gaussian_entropy(L&& log_std, const Mask& keep) {
  return GaussianEntropy<stored_t<L>>(stored(std::forward<L>(log_std)), keep);
}
template <Operand M1, Operand L1, Operand M2, Operand L2>
auto gaussian_kl(M1&& mu1, L1&& ls1, M2&& mu2, L2&& ls2) {
  return GaussianKl<stored_t<M1>, stored_t<L1>, stored_t<M2>, stored_t<L2>>(
      stored(std::forward<M1>(mu1)), stored(std::forward<L1>(ls1)), stored(std::forward<M2>(mu2)),
      stored(std::forward<L2>(ls2)), std::nullopt);
}
template <Operand M1, Operand L1, Operand M2, Operand L2>
auto gaussian_kl(M1&& mu1, L1&& ls1, M2&& mu2, L2&& ls2, const Mask& keep) {
  return GaussianKl<stored_t<M1>, stored_t<L1>, stored_t<M2>, stored_t<L2>>(
      stored(std::forward<M1>(mu1)), stored(std::forward<L1>(ls1)), stored(std::forward<M2>(mu2)),
      stored(std::forward<L2>(ls2)), keep);
}

}  // namespace odm::ad
