// Graph: an ordered list of statements over storage bound once.
//
//   Graph<float> g;
//   auto x = g.input(64, 3);                        // data: set its value before each forward
//   auto h = g.let(relu(linear(x, W1, b1)));         // one statement: fused where it can be
//   auto loss = g.let(mse(linear(h, W2, b2), y));
//   ... each step: x.assign(batch); g.forward(); g.backward(loss); optimizer.step();
//
// forward() runs the statements in order, backward() in reverse, so a value used by several
// statements is computed once and its adjoint gathered from all of them before it is propagated.
// All values, adjoints and scratch live in the graph's arena, reserved when statements are added;
// after the first step, forward and backward allocate nothing.
#pragma once

#include <algorithm>
#include <ctime>
#include <deque>
#include <memory>
#include <string>
#include <typeinfo>
#include <utility>
#include <vector>

#include "odm/ad/expression.hpp"
#include "odm/core/arena.hpp"

namespace odm::ad {

// What a graph is for. A forward-only graph (acting, evaluation) keeps no adjoints: its slots get
// no gradient storage, nodes skip the scratch only backward reads, and backward() is refused.
enum class GraphMode : unsigned char { training, forward_only };

struct BackwardOptions {
  // Add this pass's gradient to the parameters' gradients instead of overwriting them
  // (accumulating over micro-batches).
  bool accumulate_params = false;
};

template <class S>
class Graph {
 public:
  using Scalar = S;

  Graph() = default;
  explicit Graph(GraphMode mode) : mode_(mode) {}
  Graph(const Graph&) = delete;
  Graph& operator=(const Graph&) = delete;

  // A leaf whose value the caller sets before each forward. With GradMode::accumulate its
  // gradient is kept and added to by every backward pass until zero_grad().
  template <Index R = Dynamic, Index C = Dynamic>
  Var<S, R, C> input(Index rows, Index cols, GradMode mode = GradMode::none,
                     std::string name = {}) {
    if (rows < 0 || cols < 0) throw_shape("odm::ad::Graph::input", "negative size");
    if (mode == GradMode::overwrite)
      throw UsageError("odm::ad::Graph::input: inputs keep or drop gradients; use a Param");
    if (mode != GradMode::none && forward_only())
      throw UsageError("odm::ad::Graph::input: a forward-only graph keeps no gradients" +
                       (name.empty() ? std::string() : " (input '" + name + "')"));
    Slot<S>* s = new_slot(rows, cols, SlotKind::input, std::move(name));
    s->mode = mode;
    s->fresh = false;
    return Var<S, R, C>(s);
  }
  template <Index R, Index C>
  Var<S, R, C> input(GradMode mode = GradMode::none, std::string name = {}) {
    static_assert(R != Dynamic && C != Dynamic, "give the runtime shape of a Dynamic input");
    return input<R, C>(R, C, mode, std::move(name));
  }

  Mask mask(Index rows, Index cols) {
    if (rows < 0 || cols < 0) throw_shape("odm::ad::Graph::mask", "negative size");
    bool* data = arena_.allocate<bool>(static_cast<std::size_t>(rows * cols));
    std::fill(data, data + rows * cols, true);
    return Mask(data, rows, cols, this);
  }
  Indices indices(Index size) {
    if (size < 0) throw_shape("odm::ad::Graph::indices", "negative size");
    return Indices(arena_.allocate<Index>(static_cast<std::size_t>(size)), size, this);
  }

  // Add a statement: evaluate expr into a new Var on each forward.
  template <Operand E>
  auto let(E&& expr, std::string name = {}) {
    using X = expr_t<E>;
    static_assert(std::is_same_v<typename X::Scalar, S>, "expression scalar differs from graph's");
    auto statement = std::make_unique<Statement<X>>(to_expr(std::forward<E>(expr)));
    Slot<S>* target = new_slot(statement->expr.rows(), statement->expr.cols(),
                               SlotKind::intermediate, std::move(name));
    statement->target = target;
    const std::size_t params_before = params_.size();
    try {
      if constexpr (X::kMaterializes) {
        statement->expr.bind_into(*this, target);
      } else {
        statement->expr.bind(*this);
      }
    } catch (...) {  // a statement that failed to bind leaves no parameters registered
      params_.resize(params_before);
      throw;
    }
    producer_.push_back(target);
    statements_.push_back(std::move(statement));
    return Var<S, X::RowsAtCompileTime, X::ColsAtCompileTime>(target);
  }

  void forward() {
    if (profile_.empty()) {
      for (auto& s : statements_) s->forward();
      return;
    }
    for (std::size_t i = 0; i < statements_.size(); ++i) {
      const double t0 = thread_seconds();
      statements_[i]->forward();
      profile_[i].forward_seconds += thread_seconds() - t0;
    }
    ++profile_passes_;
  }

  // Opt-in per-statement timers, the calling thread's CPU seconds (a profiler for finding where a
  // step's time goes; off by default, when forward and backward pay one branch).
  // enable_profile() sizes them once.
  struct StatementProfile {
    std::string kind;  // the statement's expression type (mangled; demangle to read)
    std::string name;
    Index rows = 0, cols = 0;
    double forward_seconds = 0, backward_seconds = 0;
  };
  void enable_profile() {
    profile_.assign(statements_.size(), StatementProfile{});
    for (std::size_t i = 0; i < statements_.size(); ++i) {
      const Slot<S>* t = statements_[i]->target;
      profile_[i] = {statements_[i]->kind(), t->name, t->rows, t->cols, 0, 0};
    }
    profile_passes_ = 0;
  }
  const std::vector<StatementProfile>& profile() const { return profile_; }
  long profile_passes() const { return profile_passes_; }

  // Reverse pass from a 1x1 output (seed 1).
  void backward(const Var<S>& out, BackwardOptions options = {}) {
    if (!out.valid()) throw UsageError("odm::ad::Graph::backward: the output Var is empty");
    if (out.rows() != 1 || out.cols() != 1)
      throw UsageError("odm::ad::Graph::backward: output is " +
                       shape_string(out.rows(), out.cols()) +
                       ", not 1x1; pass a seed of its shape");
    run_backward(out, [](auto g) { g.setConstant(S(1)); }, options);
  }
  // Reverse pass with an explicit seed (the adjoint of out).
  template <class D>
  void backward(const Var<S>& out, const Eigen::DenseBase<D>& seed, BackwardOptions options = {}) {
    if (!out.valid()) throw UsageError("odm::ad::Graph::backward: the output Var is empty");
    detail::check_assign_shape("odm::ad::Graph::backward seed", out.rows(), out.cols(), seed);
    run_backward(out, [&](auto g) { g = seed.derived().array().template cast<S>(); }, options);
  }

  GraphMode mode() const { return mode_; }
  bool forward_only() const { return mode_ == GraphMode::forward_only; }
  std::size_t statements() const { return statements_.size(); }
  std::size_t bytes_reserved() const { return arena_.bytes_reserved(); }

  // ------------------------------------------------------------------------------------------
  // Used by nodes while they bind.

  Slot<S>* internal_slot(Index rows, Index cols) {
    return new_slot(rows, cols, SlotKind::intermediate, {});
  }
  template <class T = S>
  T* scratch(Index count) {
    return arena_.allocate<T>(static_cast<std::size_t>(std::max<Index>(count, 0)));
  }
  // Masks and Indices live in the arena of the graph that made them.
  template <class Data>
  void use_data(const Data& d, const char* what) {
    if (d.owner() != this)
      throw UsageError(std::string("odm::ad::Graph: a ") + what +
                       (d.owner() ? " of another graph is used here" : " that is empty is used here"));
  }
  void use_leaf(Slot<S>* s) {
    if (s->kind == SlotKind::param) {
      if (std::find(params_.begin(), params_.end(), s) == params_.end()) params_.push_back(s);
    } else if (s->owner != this) {
      throw UsageError("odm::ad::Graph: a Var of another graph is used here" +
                       (s->name.empty() ? std::string() : " (" + s->name + ")"));
    }
  }

 private:
  struct StatementBase {
    virtual ~StatementBase() = default;
    virtual void forward() = 0;
    virtual void backward() = 0;
    virtual bool requires_grad() const = 0;
    virtual const char* kind() const = 0;
    Slot<S>* target = nullptr;
  };
  template <class X>
  struct Statement final : StatementBase {
    explicit Statement(X e) : expr(std::move(e)) {}
    void forward() override {
      expr.forward();
      if constexpr (!X::kMaterializes)
        mutable_value_of<S, X::RowsAtCompileTime, X::ColsAtCompileTime>(*this->target) =
            expr.value();
    }
    void backward() override {
      if (this->target->fresh) return;  // no gradient reached this value
      if constexpr (X::kMaterializes) {
        expr.propagate();
      } else {
        expr.backward(ConstArrayMap<S, X::RowsAtCompileTime, X::ColsAtCompileTime>(
            this->target->grad, this->target->rows, this->target->cols));
      }
    }
    bool requires_grad() const override { return expr.requires_grad(); }
    const char* kind() const override { return typeid(X).name(); }
    X expr;
  };

  Slot<S>* new_slot(Index rows, Index cols, SlotKind kind, std::string name) {
    Slot<S>& s = slots_.emplace_back();
    const auto n = static_cast<std::size_t>(rows * cols);
    s.value = arena_.allocate<S>(n);
    s.grad = forward_only() ? nullptr : arena_.allocate<S>(n);
    s.rows = rows;
    s.cols = cols;
    s.kind = kind;
    s.mode = kind == SlotKind::intermediate ? GradMode::overwrite : GradMode::none;
    s.owner = this;
    s.name = std::move(name);
    return &s;
  }

  template <class Seed>
  void run_backward(const Var<S>& out, Seed&& write_seed, BackwardOptions options) {
    if (!out.valid()) throw UsageError("odm::ad::Graph::backward: the output Var is empty");
    if (forward_only())
      throw UsageError("odm::ad::Graph::backward: this graph was built forward-only (no adjoints)");
    Slot<S>* o = out.slot();
    const auto it = std::find(producer_.begin(), producer_.end(), o);
    if (it == producer_.end())
      throw UsageError("odm::ad::Graph::backward: the output is not a statement of this graph");
    const std::size_t last = static_cast<std::size_t>(it - producer_.begin());

    for (Slot<S>& s : slots_)
      if (s.kind == SlotKind::intermediate) s.fresh = true;
    for (std::size_t i = 0; i <= last; ++i)  // frozen parameters may have changed since build
      statements_[i]->target->mode =
          statements_[i]->requires_grad() ? GradMode::overwrite : GradMode::none;
    for (Slot<S>* p : params_) p->fresh = !options.accumulate_params && p->requires_grad();

    if (o->requires_grad()) {
      write_seed(grad_of(*o));
      o->fresh = false;
      if (profile_.empty()) {
        for (std::size_t i = last + 1; i-- > 0;) statements_[i]->backward();
      } else {
        for (std::size_t i = last + 1; i-- > 0;) {
          const double t0 = thread_seconds();
          statements_[i]->backward();
          profile_[i].backward_seconds += thread_seconds() - t0;
        }
      }
    }
    for (Slot<S>* p : params_) {  // a parameter no gradient reached has gradient zero
      if (p->fresh) {
        grad_of(*p).setZero();
        p->fresh = false;
      }
      if (p->requires_grad()) p->touched = true;  // this step's optimizer may move it
    }
  }

  // CPU time of the calling thread: on a shared machine wall time mostly measures the other
  // jobs; with one kernel thread it is all of a statement's work (with more, the pool's share is
  // left out).
  static double thread_seconds() {
    timespec ts{};
    ::clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
    return double(ts.tv_sec) + 1e-9 * double(ts.tv_nsec);
  }

  GraphMode mode_ = GraphMode::training;
  std::vector<StatementProfile> profile_;
  long profile_passes_ = 0;
  Arena arena_;
  std::deque<Slot<S>> slots_;  // deque: slots keep their address as the graph grows
  std::vector<std::unique_ptr<StatementBase>> statements_;
  std::vector<Slot<S>*> producer_;  // target of statement i
  std::vector<Slot<S>*> params_;    // parameters used by this graph
};

}  // namespace odm::ad
