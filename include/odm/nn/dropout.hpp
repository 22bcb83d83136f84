// Dropout: inverted dropout as torch.nn.Dropout computes it (each entry zeroed with probability p,
// the rest scaled by 1 / (1 - p), so the expectation is unchanged; in eval mode the identity),
// with its own seeded RNG so a run is a function of its seed.
//
// The graphs here are built once and replayed, so the random mask is a graph input that
// sample() refills before each forward (training) or sets to ones (eval); the layer itself is a
// leaf that returns the expression x .* mask, fusing into the caller's statement:
//
//   nn::Dropout<float> drop(0.1, /*seed=*/7);
//   auto mask = drop.mask(g, rows, width);          // once, when the graph is built
//   auto h = g.let(relu(fc(x)));  auto y = g.let(drop(h, mask));
//   ...each step: drop.sample(mask); g.forward(); g.backward(loss);
//   drop.eval(); drop.sample(mask);                 // evaluation: all ones
//
// The gradient is the mask times the upstream gradient (a fixed mask is an elementwise product,
// gradient-checked in tests/nn_dropout_test.cpp). sample() allocates nothing.
#pragma once

#include <cmath>
#include <cstdint>
#include <random>
#include <string>
#include <utility>

#include "odm/ad/ops/elementwise.hpp"
#include "odm/core/error.hpp"
#include "odm/io/state_stream.hpp"
#include "odm/nn/module.hpp"

namespace odm::nn {

template <class S>
class Dropout {
 public:
  explicit Dropout(double p, std::uint64_t seed = 0) : p_(p), rng_(seed) {
    if (!(p >= 0 && p < 1))
      throw ValueError("odm::nn::Dropout: p is " + std::to_string(p) + ", must lie in [0, 1)");
  }

  double p() const { return p_; }
  bool training() const { return training_; }
  void train(bool on = true) { training_ = on; }
  void eval() { training_ = false; }

  // The mask input for activations of rows x cols in graph g (no gradient).
  ad::Var<S> mask(ad::Graph<S>& g, Index rows, Index cols) const {
    ad::Var<S> m = g.input(rows, cols, ad::GradMode::none, "dropout_mask");
    m.value().setOnes();
    return m;
  }

  // Training: each entry 0 with probability p, else 1 / (1 - p), one raw draw of the layer's RNG
  // per entry in row-major order. Eval (or p = 0): all ones.
  void sample(const ad::Var<S>& m) {
    auto v = m.value();
    if (!training_ || p_ == 0) {
      v.setOnes();
      return;
    }
    // An entry is dropped when a raw 64-bit draw falls below p 2^64 (probability p to 2^-53),
    // without uniform_real_distribution's conversion: 13.6 against 15.3 ms CPU for the 2.5M
    // entries of a DT step's masks; the engine itself is most of what remains.
    const S keep = S(1.0 / (1.0 - p_));
    const auto cut = std::uint64_t(std::ldexp(p_, 64));
    S* data = v.data();
    for (Index i = 0; i < v.size(); ++i) data[i] = rng_() < cut ? S(0) : keep;
  }

  template <ad::Operand X>
  auto operator()(X&& x, const ad::Var<S>& m) const {
    return ad::mul(std::forward<X>(x), m);
  }

  // No parameters; the RNG travels with a run's state for an exact resume.
  template <class F>
  void visit(F&&) {}
  void save_state(io::StateWriter& w, const std::string& name) const { w.engine(name + ".rng", rng_); }
  void load_state(io::StateReader& r, const std::string& name) { r.engine(name + ".rng", rng_); }

 private:
  double p_;
  bool training_ = true;
  std::mt19937_64 rng_;
};

}  // namespace odm::nn
