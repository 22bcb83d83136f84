// Slot: where one matrix-sized value and its adjoint live, and how the adjoint is filled.
//
// Every leaf (input, parameter) and every value a graph stores has a slot. Values are row-major
// and contiguous. The adjoint follows one rule (docs/ad.md, "Accumulation"): backward always
// accumulates, and a slot that is `fresh` has not been written during the current backward pass,
// so its first contribution is assigned instead of added. That makes zeroing implicit and free,
// and lets a pass skip statements whose output no gradient reached.
#pragma once

#include <string>

#include "odm/core/eigen.hpp"

#include "odm/core/error.hpp"

namespace odm::ad {

using odm::Index;
inline constexpr Index Dynamic = Eigen::Dynamic;

enum class GradMode : unsigned char {
  none,        // no gradient wanted (data inputs, frozen parameters)
  accumulate,  // gradients add up across backward passes until the owner zeroes them
  overwrite,   // each backward pass writes this pass's gradient (parameters, intermediates)
};

enum class SlotKind : unsigned char { input, param, intermediate };

template <class S>
struct Slot {
  S* value = nullptr;
  S* grad = nullptr;
  Index rows = 0;
  Index cols = 0;
  GradMode mode = GradMode::none;
  SlotKind kind = SlotKind::intermediate;
  bool fresh = true;            // adjoint not yet written in this backward pass
  // A parameter's gradient was written (by a graph's backward, or set_grad) since the optimizer
  // last stepped it; an optimizer moves only touched parameters (docs/design/0040).
  bool touched = false;
  const void* owner = nullptr;  // the graph that created it (null for parameters)
  std::string name;

  Index size() const { return rows * cols; }
  bool requires_grad() const { return mode != GradMode::none; }
};

// Eigen's rule: a column vector must be column-major; everything else here is row-major.
template <Index R, Index C>
inline constexpr int storage_order = (C == 1 && R != 1) ? Eigen::ColMajor : Eigen::RowMajor;

template <class S, Index R = Dynamic, Index C = Dynamic>
using ArrayMap = Eigen::Map<Eigen::Array<S, R, C, storage_order<R, C>>>;
template <class S, Index R = Dynamic, Index C = Dynamic>
using ConstArrayMap = Eigen::Map<const Eigen::Array<S, R, C, storage_order<R, C>>>;
template <class S, Index R = Dynamic, Index C = Dynamic>
using MatrixMap = Eigen::Map<Eigen::Matrix<S, R, C, storage_order<R, C>>>;

template <class S, Index R = Dynamic, Index C = Dynamic>
ConstArrayMap<S, R, C> value_of(const Slot<S>& s) {
  return ConstArrayMap<S, R, C>(s.value, s.rows, s.cols);
}
template <class S, Index R = Dynamic, Index C = Dynamic>
ArrayMap<S, R, C> mutable_value_of(Slot<S>& s) {
  return ArrayMap<S, R, C>(s.value, s.rows, s.cols);
}
template <class S, Index R = Dynamic, Index C = Dynamic>
ArrayMap<S, R, C> grad_of(Slot<S>& s) {
  return ArrayMap<S, R, C>(s.grad, s.rows, s.cols);
}

// Add the adjoint expression g into the slot (assign if it is the pass's first contribution).
template <Index R = Dynamic, Index C = Dynamic, class S, class G>
void accumulate(Slot<S>& s, const G& g) {
  auto m = grad_of<S, R, C>(s);
  if (s.fresh) {
    m = g;
    s.fresh = false;
  } else {
    m += g;
  }
}

// Adjoint storage a kernel writes into directly: returns whether to add (false: assign) and marks
// the slot written. The caller must then write every entry.
template <class S>
bool begin_write(Slot<S>& s) {
  const bool add = !s.fresh;
  s.fresh = false;
  return add;
}

// Make a fresh slot's adjoint all zero so that a kernel can scatter-add into parts of it.
template <class S>
void prepare_scatter(Slot<S>& s) {
  if (s.fresh) {
    grad_of(s).setZero();
    s.fresh = false;
  }
}

}  // namespace odm::ad
