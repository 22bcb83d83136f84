// The node protocol of odm's expression templates, and the two kinds of node.
//
// A statement `g.let(expr)` is a tree of node objects held by value. Every node provides
//
//   Scalar, RowsAtCompileTime, ColsAtCompileTime   element type, compile-time shape (or Dynamic)
//   rows(), cols()                                 runtime shape, checked at construction
//   bind(graph)                                    reserve buffers once, when the graph is built
//   forward()                                      compute whatever it stores (children first)
//   value()                                        its value as an Eigen array expression
//   requires_grad()                                whether any leaf below wants a gradient
//   backward(g)                                    take the adjoint expression g of its value
//                                                  and accumulate into its children
//
// A lazy node (add, relu, scale, broadcast, ...) stores nothing: its value() is an Eigen
// expression over its children's values, so a chain of them fuses into the one loop that
// consumes it, and backward passes an adjoint expression down the same way. A stored node
// (matmul, softmax, layer norm, exp, reductions, ...) computes its value into a slot because its
// kernel needs memory or because recomputing it in backward would cost more than keeping it; the
// root of a statement, when stored, writes straight into the statement's target.
// docs/ad.md explains the rules and walks through adding a node.
#pragma once

#include <type_traits>
#include <utility>

#include "odm/ad/slot.hpp"
#include "odm/ad/var.hpp"

namespace odm::ad {

template <class S>
class Graph;

// ---------------------------------------------------------------------------------------------
// Compile-time shapes

constexpr bool dims_compatible(Index a, Index b) { return a == Dynamic || b == Dynamic || a == b; }
constexpr Index merge_dims(Index a, Index b) { return a == Dynamic ? b : a; }

namespace detail {
inline void check_same_shape(const char* op, Index r1, Index c1, Index r2, Index c2) {
  if (r1 != r2 || c1 != c2) throw_shape_mismatch(op, "operand shapes differ", r1, c1, r2, c2);
}
}  // namespace detail

// ---------------------------------------------------------------------------------------------
// What can appear in an expression: nodes, and the handles Var and Param (wrapped as leaves).

template <class T>
concept Node = requires {
  requires std::remove_cvref_t<T>::kIsNode;
};

template <class T>
struct is_handle : std::false_type {};
template <class S, Index R, Index C>
struct is_handle<Var<S, R, C>> : std::true_type {};
template <class S, Index R, Index C>
struct is_handle<Param<S, R, C>> : std::true_type {};

template <class T>
concept Operand = Node<T> || is_handle<std::remove_cvref_t<T>>::value;

// A Var or Param inside an expression: its value and adjoint live in its slot.
template <class S, Index R = Dynamic, Index C = Dynamic>
class Leaf {
 public:
  using Scalar = S;
  static constexpr Index RowsAtCompileTime = R, ColsAtCompileTime = C;
  static constexpr bool kIsNode = true, kStored = true, kMaterializes = false;

  explicit Leaf(Slot<S>* slot) : slot_(slot) {
    if (slot == nullptr) throw UsageError("odm::ad: an expression uses an empty Var or Param");
  }
  Index rows() const { return slot_->rows; }
  Index cols() const { return slot_->cols; }
  void bind(Graph<S>& g) { g.use_leaf(slot_); }
  void forward() {}
  auto value() const { return value_of<S, R, C>(*slot_); }
  bool requires_grad() const { return slot_->requires_grad(); }
  template <class G>
  void backward(const G& g) {
    if (requires_grad()) accumulate<R, C>(*slot_, g);
  }
  void propagate() {}
  Slot<S>* slot() const { return slot_; }

 private:
  Slot<S>* slot_;
};

template <class T>
struct is_param : std::false_type {};
template <class S, Index R, Index C>
struct is_param<Param<S, R, C>> : std::true_type {};

template <Operand T>
auto to_expr(T&& x) {
  using D = std::remove_cvref_t<T>;
  static_assert(!(is_param<D>::value && std::is_rvalue_reference_v<T&&>),
                "odm::ad: a temporary Param would die before the graph that uses it");
  if constexpr (is_handle<D>::value) {
    return Leaf<typename D::Scalar, D::RowsAtCompileTime, D::ColsAtCompileTime>(x.slot());
  } else {
    return D(std::forward<T>(x));
  }
}
template <class T>
using expr_t = decltype(to_expr(std::declval<T>()));

template <class T>
using scalar_of = typename expr_t<T>::Scalar;

template <class A, class B>
concept SameScalar = std::is_same_v<typename expr_t<A>::Scalar, typename expr_t<B>::Scalar>;

// ---------------------------------------------------------------------------------------------
// Child holders: bind, forward and requires_grad over a node's children.

template <class A>
struct UnaryChildren {
  A a_;
  template <class S>
  void bind_children(Graph<S>& g) {
    a_.bind(g);
  }
  void forward_children() { a_.forward(); }
  bool children_require_grad() const { return a_.requires_grad(); }
};

template <class A, class B>
struct BinaryChildren {
  A a_;
  B b_;
  template <class S>
  void bind_children(Graph<S>& g) {
    a_.bind(g);
    b_.bind(g);
  }
  void forward_children() {
    a_.forward();
    b_.forward();
  }
  bool children_require_grad() const { return a_.requires_grad() || b_.requires_grad(); }
};

// A node whose value is an Eigen expression of its children's values.
template <class Derived>
struct LazyNode {
  static constexpr bool kIsNode = true, kStored = false, kMaterializes = false;
  template <class S>
  void bind(Graph<S>& g) {
    self().bind_children(g);
  }
  void forward() { self().forward_children(); }
  bool requires_grad() const { return self().children_require_grad(); }

 private:
  Derived& self() { return static_cast<Derived&>(*this); }
  const Derived& self() const { return static_cast<const Derived&>(*this); }
};

// A node that computes its value into a slot. Derived provides compute() (children's values are
// ready) and propagate() (its adjoint in the slot is complete; push it to the children).
template <class Derived, class S>
struct StoredNode {
  static constexpr bool kIsNode = true, kStored = true, kMaterializes = true;

  void bind(Graph<S>& g) {
    self().bind_children(g);
    slot_ = g.internal_slot(self().rows(), self().cols());
    self().bind_scratch(g);
  }
  // As the root of a statement: write into the statement's target.
  void bind_into(Graph<S>& g, Slot<S>* target) {
    self().bind_children(g);
    slot_ = target;
    self().bind_scratch(g);
  }
  void bind_scratch(Graph<S>&) {}
  void forward() {
    self().forward_children();
    self().compute();
  }
  bool requires_grad() const { return self().children_require_grad(); }
  auto value() const {
    return value_of<S, Derived::RowsAtCompileTime, Derived::ColsAtCompileTime>(*slot_);
  }
  template <class G>
  void backward(const G& g) {
    if (!requires_grad()) return;
    accumulate<Derived::RowsAtCompileTime, Derived::ColsAtCompileTime>(*slot_, g);
    self().propagate();
  }
  Slot<S>* slot() const { return slot_; }

 protected:
  auto out() const {
    return mutable_value_of<S, Derived::RowsAtCompileTime, Derived::ColsAtCompileTime>(*slot_);
  }
  auto out_grad() const {
    return ConstArrayMap<S, Derived::RowsAtCompileTime, Derived::ColsAtCompileTime>(
        slot_->grad, slot_->rows, slot_->cols);
  }
  Slot<S>* slot_ = nullptr;

 private:
  Derived& self() { return static_cast<Derived&>(*this); }
  const Derived& self() const { return static_cast<const Derived&>(*this); }
};

// Evaluates a lazy expression into a slot, for kernels that need their input in memory.
template <class A>
class Materialize : public StoredNode<Materialize<A>, typename A::Scalar>, public UnaryChildren<A> {
 public:
  using Scalar = typename A::Scalar;
  static constexpr Index RowsAtCompileTime = A::RowsAtCompileTime;
  static constexpr Index ColsAtCompileTime = A::ColsAtCompileTime;
  explicit Materialize(A a) : UnaryChildren<A>{std::move(a)} {}
  Index rows() const { return this->a_.rows(); }
  Index cols() const { return this->a_.cols(); }
  void compute() { this->out() = this->a_.value(); }
  void propagate() { this->a_.backward(this->out_grad()); }
};

// The operand as a node whose value is in memory: itself if stored, else materialised.
template <Operand T>
auto stored(T&& x) {
  auto e = to_expr(std::forward<T>(x));
  if constexpr (decltype(e)::kStored) {
    return e;
  } else {
    return Materialize<decltype(e)>(std::move(e));
  }
}
template <class T>
using stored_t = decltype(stored(std::declval<T>()));

}  // namespace odm::ad
