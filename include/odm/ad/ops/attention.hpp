// Scaled dot-product attention over a batch of sequences and heads, as one stored node.
//
// Rows hold tokens, sequence after sequence: q is (batch * q_len) x width, k and v are
// (batch * k_len) x width, and head h owns columns [h * d, (h + 1) * d) with d = width / heads.
// For each sequence b and head h:
//
//   S = Q K^T / sqrt(d)   (masked: a key that is padding, or later than the query when causal)
//   P = softmax(S),  O = P V
//
// A query row whose keys are all masked gets O = 0 and no gradient (as masked softmax does).
// Backward, with G = dO:  dP = G V^T,  dS = P (dP - rowsum(dP P)) / sqrt(d),
//                         dQ = dS K,  dK = dS^T Q,  dV = P^T G.
// One node instead of batch * heads matmul and softmax nodes: the per-(b, h) products are small
// GEMMs on strided views of the operands, so nothing is copied or split, and the probabilities
// are the only thing kept for backward (the masks may be refilled once forward has run).
#pragma once

#include <cmath>
#include <limits>
#include <optional>
#include <utility>

#include "odm/ad/graph.hpp"
#include "odm/kernels/gemm.hpp"

namespace odm::ad {

struct AttentionShape {
  Index batch = 1;   // sequences
  Index heads = 1;
  bool causal = false;  // query i sees keys j <= i + (k_len - q_len)
};

template <class QE, class KE, class VE>
class Attention : public StoredNode<Attention<QE, KE, VE>, typename QE::Scalar> {
 public:
  using Scalar = typename QE::Scalar;
  static constexpr Index RowsAtCompileTime = QE::RowsAtCompileTime;
  static constexpr Index ColsAtCompileTime = VE::ColsAtCompileTime;
  static_assert(dims_compatible(QE::ColsAtCompileTime, KE::ColsAtCompileTime) &&
                    dims_compatible(KE::ColsAtCompileTime, VE::ColsAtCompileTime),
                "odm::ad::attention: q, k and v must have the same width");

  Attention(QE q, KE k, VE v, AttentionShape shape, std::optional<Mask> key_mask)
      : q_(std::move(q)), k_(std::move(k)), v_(std::move(v)), shape_(shape), mask_(key_mask) {
    constexpr const char* op = "odm::ad::attention";
    if (shape_.batch <= 0 || shape_.heads <= 0)
      throw_shape(op, "batch and heads must be positive");
    if (q_.cols() != k_.cols() || k_.cols() != v_.cols())
      throw_shape_mismatch(op, "q, k and v must have the same width", q_.rows(), q_.cols(),
                           v_.rows(), v_.cols());
    if (k_.rows() != v_.rows())
      throw_shape_mismatch(op, "k and v must have the same rows", k_.rows(), k_.cols(), v_.rows(),
                           v_.cols());
    if (q_.cols() % shape_.heads != 0)
      throw_shape(op, "width " + std::to_string(q_.cols()) + " is not divisible by " +
                          std::to_string(shape_.heads) + " heads");
    if (q_.rows() % shape_.batch != 0 || k_.rows() % shape_.batch != 0)
      throw_shape(op, "q rows (" + std::to_string(q_.rows()) + ") and k rows (" +
                          std::to_string(k_.rows()) + ") must be multiples of the batch (" +
                          std::to_string(shape_.batch) + ")");
    tq_ = q_.rows() / shape_.batch;
    tk_ = k_.rows() / shape_.batch;
    if (mask_ && (mask_->rows() != shape_.batch || mask_->cols() != tk_))
      throw_shape_mismatch(op, "the key mask must be batch x k_len", shape_.batch, tk_,
                           mask_->rows(), mask_->cols());
    d_ = q_.cols() / shape_.heads;
  }
  Index rows() const { return q_.rows(); }
  Index cols() const { return v_.cols(); }

  void bind_children(Graph<Scalar>& g) { q_.bind(g), k_.bind(g), v_.bind(g); }
  void forward_children() { q_.forward(), k_.forward(), v_.forward(); }
  bool children_require_grad() const {
    return q_.requires_grad() || k_.requires_grad() || v_.requires_grad();
  }
  void bind_scratch(Graph<Scalar>& g) {
    if (mask_) g.use_data(*mask_, "Mask");
    const Index n = shape_.batch * shape_.heads * tq_ * tk_;
    p_ = g.scratch(n);
    if (!g.forward_only()) ds_ = g.scratch(n);  // dS: backward only
  }

  void compute() {
    const Index D = cols(), d = d_;
    const Scalar scale = Scalar(1 / std::sqrt(double(std::max<Index>(d, 1))));
    const Scalar* Q = q_.slot()->value;
    const Scalar* K = k_.slot()->value;
    const Scalar* V = v_.slot()->value;
    Scalar* O = this->slot_->value;
    for_sequences([&](Index b) {
      for (Index h = 0; h < shape_.heads; ++h) {
        Scalar* P = probs(b, h);
        kernels::gemm<Scalar>(tq_, tk_, d, Q + b * tq_ * D + h * d, D, kernels::Trans::no,
                              K + b * tk_ * D + h * d, D, kernels::Trans::yes, P, tk_, false);
        softmax_rows(P, b, scale);
        kernels::gemm<Scalar>(tq_, d, tk_, P, tk_, kernels::Trans::no, V + b * tk_ * D + h * d, D,
                              kernels::Trans::no, O + b * tq_ * D + h * d, D, false);
      }
    });
  }

  void propagate() {
    const Index D = cols(), d = d_;
    const Scalar scale = Scalar(1 / std::sqrt(double(std::max<Index>(d, 1))));
    const Scalar* G = this->slot_->grad;
    const Scalar* Q = q_.slot()->value;
    const Scalar* K = k_.slot()->value;
    const Scalar* V = v_.slot()->value;
    const bool need_scores = q_.requires_grad() || k_.requires_grad();
    if (need_scores) {  // dS for every (b, h), before any operand adjoint is written (aliasing)
      for_sequences([&](Index b) {
        for (Index h = 0; h < shape_.heads; ++h) {
          const Scalar* P = probs(b, h);
          Scalar* dS = ds_ + (P - p_);
          kernels::gemm<Scalar>(tq_, tk_, d, G + b * tq_ * D + h * d, D, kernels::Trans::no,
                                V + b * tk_ * D + h * d, D, kernels::Trans::yes, dS, tk_, false);
          for (Index i = 0; i < tq_; ++i) {
            Eigen::Map<Eigen::Array<Scalar, 1, Dynamic>> ds(dS + i * tk_, tk_);
            const Eigen::Map<const Eigen::Array<Scalar, 1, Dynamic>> p(P + i * tk_, tk_);
            const Scalar dot = (ds * p).sum();
            ds = p * (ds - dot) * scale;
          }
        }
      });
    }
    // Each operand's adjoint is written block by block; the blocks tile it exactly once, so one
    // begin_write decides for all of them whether to assign or add.
    if (q_.requires_grad()) {
      Slot<Scalar>& s = *q_.slot();
      const bool add = begin_write(s);
      for_sequences([&](Index b) {
        for (Index h = 0; h < shape_.heads; ++h)
          kernels::gemm<Scalar>(tq_, d, tk_, scores_grad(b, h), tk_, kernels::Trans::no,
                                K + b * tk_ * D + h * d, D, kernels::Trans::no,
                                s.grad + b * tq_ * D + h * d, D, add);
      });
    }
    if (k_.requires_grad()) {
      Slot<Scalar>& s = *k_.slot();
      const bool add = begin_write(s);
      for_sequences([&](Index b) {
        for (Index h = 0; h < shape_.heads; ++h)
          kernels::gemm<Scalar>(tk_, d, tq_, scores_grad(b, h), tk_, kernels::Trans::yes,
                                Q + b * tq_ * D + h * d, D, kernels::Trans::no,
                                s.grad + b * tk_ * D + h * d, D, add);
      });
    }
    if (v_.requires_grad()) {
      Slot<Scalar>& s = *v_.slot();
      const bool add = begin_write(s);
      for_sequences([&](Index b) {
        for (Index h = 0; h < shape_.heads; ++h)
          kernels::gemm<Scalar>(tk_, d, tq_, probs(b, h), tk_, kernels::Trans::yes,
                                G + b * tq_ * D + h * d, D, kernels::Trans::no,
                                s.grad + b * tk_ * D + h * d, D, add);
      });
    }
    // Children propagate after all three adjoints are complete (q, k, v may share a producer).
    if (q_.requires_grad()) q_.propagate();
    if (k_.requires_grad()) k_.propagate();
    if (v_.requires_grad()) v_.propagate();
  }

 private:
  // Runs fn(b) for every sequence; sequences touch disjoint rows and scratch, so with kernel
  // threads (0031) and enough work they are split into one contiguous range per thread.
  template <class F>
  void for_sequences(F&& fn) const {
    const double flops = 4.0 * double(shape_.batch) * double(tq_) * double(tk_) * double(cols());
    const int parts = int(std::min<Index>(kernels::num_threads(), shape_.batch));
    if (parts <= 1 || flops < kernels::kParallelFlops) {
      for (Index b = 0; b < shape_.batch; ++b) fn(b);
      return;
    }
    ThreadPool::global().run_strided(parts, parts, [&](Index p) {
      for (Index b = shape_.batch * p / parts; b < shape_.batch * (p + 1) / parts; ++b) fn(b);
    });
  }

  Scalar* probs(Index b, Index h) const { return p_ + (b * shape_.heads + h) * tq_ * tk_; }
  const Scalar* scores_grad(Index b, Index h) const {
    return ds_ + (b * shape_.heads + h) * tq_ * tk_;
  }

  // Scales, masks and normalises the tq x tk scores of sequence b in place.
  void softmax_rows(Scalar* P, Index b, Scalar scale) const {
    constexpr Scalar ninf = -std::numeric_limits<Scalar>::infinity();
    const bool* keep = mask_ ? mask_->data() + b * tk_ : nullptr;
    for (Index i = 0; i < tq_; ++i) {
      Eigen::Map<Eigen::Array<Scalar, 1, Dynamic>> row(P + i * tk_, tk_);
      // Keys visible to query i: all, or j <= i + (tk - tq) when causal.
      const Index visible =
          shape_.causal ? std::clamp<Index>(i + (tk_ - tq_) + 1, 0, tk_) : tk_;
      Scalar mx = ninf;
      for (Index j = 0; j < tk_; ++j) {
        const bool kept = j < visible && (!keep || keep[j]);
        row(j) = kept ? row(j) * scale : ninf;
        mx = std::max(mx, row(j));
      }
      if (mx == ninf) {
        row.setZero();
        continue;
      }
      row = (row - mx).exp();
      row *= Scalar(1) / row.sum();
    }
  }

  QE q_;
  KE k_;
  VE v_;
  AttentionShape shape_;
  std::optional<Mask> mask_;
  Index tq_ = 0, tk_ = 0, d_ = 0;
  Scalar* p_ = nullptr;
  Scalar* ds_ = nullptr;
};

template <Operand Q, Operand K, Operand V>
  requires SameScalar<Q, K> && SameScalar<Q, V>
auto attention(Q&& q, K&& k, V&& v, AttentionShape shape) {
  return Attention<stored_t<Q>, stored_t<K>, stored_t<V>>(
      stored(std::forward<Q>(q)), stored(std::forward<K>(k)), stored(std::forward<V>(v)), shape,
      std::nullopt);
}
// key_mask: batch x k_len, true where the key is a real token (false: padding).
template <Operand Q, Operand K, Operand V>
  requires SameScalar<Q, K> && SameScalar<Q, V>
auto attention(Q&& q, K&& k, V&& v, AttentionShape shape, const Mask& key_mask) {
  return Attention<stored_t<Q>, stored_t<K>, stored_t<V>>(
      stored(std::forward<Q>(q)), stored(std::forward<K>(k)), stored(std::forward<V>(v)), shape,
      key_mask);
}

}  // namespace odm::ad
