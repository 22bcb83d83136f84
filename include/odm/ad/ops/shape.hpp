// Moving blocks around: transposes, slices, concatenation and row-major reshapes.
//
// transpose(x) is a lazy view: no copy forward, backward hands g^T to x. As a matmul operand it
// costs nothing at all (matmul.hpp passes the transposition to the GEMM).
//
// slice_rows / slice_cols and reshape (with merge_rows / split_rows) are lazy views of a stored
// operand: no copy forward; backward adds g into the matching part of the operand's adjoint.
// concat_rows / concat_cols are stored: they copy each part into place, and hand each part its
// block of the adjoint.
//
// merge_rows(x, k) turns every k consecutive rows into one row: (B*T*K) x e token rows become
// (B*T) x (K*e) step rows. In row-major storage that is the same memory, so it costs nothing.
// split_rows(x, k) is the inverse.
#pragma once

#include <tuple>
#include <utility>

#include "odm/ad/graph.hpp"

namespace odm::ad {

// The transpose of a value.
template <class A>
class Transpose : public LazyNode<Transpose<A>>, public UnaryChildren<A> {
 public:
  using Scalar = typename A::Scalar;
  static constexpr Index RowsAtCompileTime = A::ColsAtCompileTime;
  static constexpr Index ColsAtCompileTime = A::RowsAtCompileTime;
  explicit Transpose(A a) : UnaryChildren<A>{std::move(a)} {}
  Index rows() const { return this->a_.cols(); }
  Index cols() const { return this->a_.rows(); }
  auto value() const { return this->a_.value().transpose(); }
  template <class G>
  void backward(const G& g) {
    if (this->a_.requires_grad()) this->a_.backward(g.transpose());
  }
  const A& child() const { return this->a_; }
  A& child() { return this->a_; }
};

template <Operand A>
auto transpose(A&& a) {
  return Transpose<expr_t<A>>(to_expr(std::forward<A>(a)));
}

template <class A, bool Rows>
class Slice : public LazyNode<Slice<A, Rows>>, public UnaryChildren<A> {
 public:
  using Scalar = typename A::Scalar;
  static constexpr Index RowsAtCompileTime = Rows ? Dynamic : A::RowsAtCompileTime;
  static constexpr Index ColsAtCompileTime = Rows ? A::ColsAtCompileTime : Dynamic;

  Slice(A a, Index start, Index count) : UnaryChildren<A>{std::move(a)}, start_(start), count_(count) {
    const Index extent = Rows ? this->a_.rows() : this->a_.cols();
    if (start < 0 || count < 0 || start + count > extent)
      throw_shape(Rows ? "odm::ad::slice_rows" : "odm::ad::slice_cols",
                  "range [" + std::to_string(start) + ", " + std::to_string(start + count) +
                      ") is outside " + (Rows ? "the rows" : "the columns") + " of a " +
                      shape_string(this->a_.rows(), this->a_.cols()) + " operand");
  }
  Index rows() const { return Rows ? count_ : this->a_.rows(); }
  Index cols() const { return Rows ? this->a_.cols() : count_; }
  auto value() const { return block(this->a_.value()); }
  template <class G>
  void backward(const G& g) {
    if (!this->a_.requires_grad()) return;
    Slot<Scalar>& s = *this->a_.slot();
    prepare_scatter(s);
    block(grad_of<Scalar, A::RowsAtCompileTime, A::ColsAtCompileTime>(s)) += g;
    this->a_.propagate();
  }

 private:
  template <class M>
  auto block(M&& m) const {
    if constexpr (Rows)
      return m.middleRows(start_, count_);
    else
      return m.middleCols(start_, count_);
  }
  Index start_, count_;
};

template <Operand A>
auto slice_rows(A&& a, Index start, Index count) {
  return Slice<stored_t<A>, true>(stored(std::forward<A>(a)), start, count);
}
template <Operand A>
auto slice_cols(A&& a, Index start, Index count) {
  return Slice<stored_t<A>, false>(stored(std::forward<A>(a)), start, count);
}

// The same row-major memory seen with another shape.
template <class A, Index R, Index C>
class Reshape : public LazyNode<Reshape<A, R, C>>, public UnaryChildren<A> {
 public:
  using Scalar = typename A::Scalar;
  static constexpr Index RowsAtCompileTime = R;
  static constexpr Index ColsAtCompileTime = C;

  Reshape(A a, Index rows, Index cols, const char* op)
      : UnaryChildren<A>{std::move(a)}, rows_(rows), cols_(cols) {
    if (rows < 0 || cols < 0 || rows * cols != this->a_.rows() * this->a_.cols())
      throw_shape_mismatch(op, "sizes differ", this->a_.rows(), this->a_.cols(), rows, cols);
  }
  Index rows() const { return rows_; }
  Index cols() const { return cols_; }
  auto value() const {
    return ConstArrayMap<Scalar, R, C>(this->a_.slot()->value, rows_, cols_);
  }
  template <class G>
  void backward(const G& g) {
    if (!this->a_.requires_grad()) return;
    Slot<Scalar>& s = *this->a_.slot();
    ArrayMap<Scalar, R, C> d(s.grad, rows_, cols_);
    if (begin_write(s))
      d += g;
    else
      d = g;
    this->a_.propagate();
  }

 private:
  Index rows_, cols_;
};

template <Operand A>
auto reshape(A&& a, Index rows, Index cols) {
  return Reshape<stored_t<A>, Dynamic, Dynamic>(stored(std::forward<A>(a)), rows, cols,
                                                "odm::ad::reshape");
}

// Every k consecutive rows become one row: (n k) x e -> n x (k e).
template <Operand A>
auto merge_rows(A&& a, Index k) {
  using E = stored_t<A>;
  auto e = stored(std::forward<A>(a));
  if (k <= 0 || e.rows() % k != 0)
    throw_shape("odm::ad::merge_rows", "cannot merge " + std::to_string(e.rows()) +
                                           " rows in groups of " + std::to_string(k));
  const Index rows = e.rows() / k, cols = e.cols() * k;
  return Reshape<E, Dynamic, Dynamic>(std::move(e), rows, cols, "odm::ad::merge_rows");
}

// Each row becomes k rows: n x (k e) -> (n k) x e.
template <Operand A>
auto split_rows(A&& a, Index k) {
  using E = stored_t<A>;
  auto e = stored(std::forward<A>(a));
  if (k <= 0 || e.cols() % k != 0)
    throw_shape("odm::ad::split_rows", "cannot split rows of " + std::to_string(e.cols()) +
                                           " columns into " + std::to_string(k) + " parts");
  const Index rows = e.rows() * k, cols = e.cols() / k;
  return Reshape<E, Dynamic, Dynamic>(std::move(e), rows, cols, "odm::ad::split_rows");
}

// Parts placed one after another along rows (Rows = true) or columns.
template <bool Rows, class... Parts>
class Concat : public StoredNode<Concat<Rows, Parts...>,
                                 typename std::tuple_element_t<0, std::tuple<Parts...>>::Scalar> {
  using First = std::tuple_element_t<0, std::tuple<Parts...>>;

 public:
  using Scalar = typename First::Scalar;
  static_assert((std::is_same_v<Scalar, typename Parts::Scalar> && ...),
                "odm::ad::concat: part scalars differ");
  static constexpr Index sum_static(auto... d) {
    return ((d == Dynamic) || ...) ? Dynamic : (d + ...);
  }
  static constexpr Index RowsAtCompileTime =
      Rows ? sum_static(Parts::RowsAtCompileTime...) : First::RowsAtCompileTime;
  static constexpr Index ColsAtCompileTime =
      Rows ? First::ColsAtCompileTime : sum_static(Parts::ColsAtCompileTime...);
  static_assert(Rows ? (dims_compatible(First::ColsAtCompileTime, Parts::ColsAtCompileTime) && ...)
                     : (dims_compatible(First::RowsAtCompileTime, Parts::RowsAtCompileTime) && ...),
                "odm::ad::concat: parts differ along the other dimension");

  explicit Concat(Parts... parts) : parts_(std::move(parts)...) {
    const auto& f = std::get<0>(parts_);
    auto check = [&](const auto& p) {
      if (Rows ? p.cols() != f.cols() : p.rows() != f.rows())
        throw_shape_mismatch(Rows ? "odm::ad::concat_rows" : "odm::ad::concat_cols",
                             Rows ? "parts have different column counts"
                                  : "parts have different row counts",
                             f.rows(), f.cols(), p.rows(), p.cols());
    };
    std::apply([&](const auto&... p) { (check(p), ...); }, parts_);
  }
  Index rows() const {
    if constexpr (Rows)
      return std::apply([](const auto&... p) { return (p.rows() + ...); }, parts_);
    else
      return std::get<0>(parts_).rows();
  }
  Index cols() const {
    if constexpr (Rows)
      return std::get<0>(parts_).cols();
    else
      return std::apply([](const auto&... p) { return (p.cols() + ...); }, parts_);
  }

  void bind_children(Graph<Scalar>& g) {
    std::apply([&](auto&... p) { (p.bind(g), ...); }, parts_);
  }
  void forward_children() {
    std::apply([](auto&... p) { (p.forward(), ...); }, parts_);
  }
  bool children_require_grad() const {
    return std::apply([](const auto&... p) { return (p.requires_grad() || ...); }, parts_);
  }

  void compute() {
    auto y = this->out();
    Index offset = 0;
    auto place = [&](const auto& p) {
      block(y, offset, p) = p.value();
      offset += extent(p);
    };
    std::apply([&](const auto&... p) { (place(p), ...); }, parts_);
  }
  void propagate() {
    const auto g = this->out_grad();
    Index offset = 0;
    auto hand_back = [&](auto& p) {
      if (p.requires_grad()) p.backward(block(g, offset, p));
      offset += extent(p);
    };
    std::apply([&](auto&... p) { (hand_back(p), ...); }, parts_);
  }

 private:
  static Index extent(const auto& p) { return Rows ? p.rows() : p.cols(); }
  template <class M, class P>
  static auto block(M&& m, Index offset, const P& p) {
    if constexpr (Rows)
      return m.middleRows(offset, p.rows());
    else
      return m.middleCols(offset, p.cols());
  }
  std::tuple<Parts...> parts_;
};

template <Operand... Parts>
  requires(sizeof...(Parts) >= 1)
auto concat_rows(Parts&&... parts) {
  return Concat<true, expr_t<Parts>...>(to_expr(std::forward<Parts>(parts))...);
}
template <Operand... Parts>
  requires(sizeof...(Parts) >= 1)
auto concat_cols(Parts&&... parts) {
  return Concat<false, expr_t<Parts>...>(to_expr(std::forward<Parts>(parts))...);
}

}  // namespace odm::ad
