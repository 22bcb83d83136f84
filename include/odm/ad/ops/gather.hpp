// gather_rows(table, indices): row indices[i] of table as row i (an embedding lookup).
// Backward scatter-adds each row of g into the table row it came from, so repeated indices sum.
// Indices are data: they are checked against the table on every forward, and one out of range
// raises ValueError naming its position. Forward keeps the indices it used, so backward scatters
// to the same rows even if the caller has refilled the Indices for the next batch.
#pragma once

#include <string>
#include <utility>

#include "odm/ad/graph.hpp"

namespace odm::ad {

template <class T>
class GatherRows : public StoredNode<GatherRows<T>, typename T::Scalar>, public UnaryChildren<T> {
 public:
  using Scalar = typename T::Scalar;
  static constexpr Index RowsAtCompileTime = Dynamic;
  static constexpr Index ColsAtCompileTime = T::ColsAtCompileTime;

  GatherRows(T table, Indices indices) : UnaryChildren<T>{std::move(table)}, indices_(indices) {}
  Index rows() const { return indices_.size(); }
  Index cols() const { return this->a_.cols(); }
  void bind_scratch(Graph<Scalar>& g) {
    g.use_data(indices_, "Indices");
    used_ = g.template scratch<Index>(rows());
  }

  void compute() {
    const auto table = this->a_.value();
    auto y = this->out();
    const Index n = this->a_.rows();
    for (Index i = 0; i < rows(); ++i) {
      const Index r = indices_.data()[i];
      if (r < 0 || r >= n)
        throw ValueError("odm::ad::gather_rows: index " + std::to_string(r) + " at position " +
                         std::to_string(i) + " is outside the table's " + std::to_string(n) +
                         " rows");
      used_[i] = r;
      y.row(i) = table.row(r);
    }
  }
  void propagate() {
    if (!this->a_.requires_grad()) return;
    Slot<Scalar>& s = *this->a_.slot();
    prepare_scatter(s);
    auto d = grad_of<Scalar, T::RowsAtCompileTime, T::ColsAtCompileTime>(s);
    const auto g = this->out_grad();
    for (Index i = 0; i < rows(); ++i) d.row(used_[i]) += g.row(i);
    this->a_.propagate();
  }

 private:
  Indices indices_;
  Index* used_ = nullptr;  // the indices of the last forward
};

template <Operand T>
auto gather_rows(T&& table, const Indices& indices) {
  return GatherRows<stored_t<T>>(stored(std::forward<T>(table)), indices);
}

}  // namespace odm::ad
