// check_gradients: compares a graph's reverse-mode gradients with central differences, in double.
//
// It is the one test every op and layer passes (tests/ad_*). Beyond the numbers it checks the
// accumulation rules of docs/ad.md:
//   * parameter gradients are pre-filled with NaN (first pass) and +inf (second pass): an entry an
//     op forgets to write shows up, and a second backward must overwrite, not add;
//   * input gradients are pre-filled with random values: backward must add to them, so after two
//     passes they hold prefill + 2 x gradient;
//   * constant inputs (no gradient wanted) must come back untouched.
// The output is reduced with a random upstream seed W, L = sum(W .* out), so every output entry
// is tested with its own weight.
#pragma once

#include <cmath>
#include <functional>
#include <limits>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "odm/ad/graph.hpp"

namespace odm::ad {

struct GradientCheckOptions {
  double eps = 1e-6;   // central-difference step (PyTorch's gradcheck default)
  double atol = 1e-5;  // |analytic - numeric| <= atol + rtol |numeric|
  double rtol = 1e-3;
  unsigned seed = 1;   // upstream seed and input-gradient prefill
};

enum class LeafKind { param, input, constant };

struct LeafSpec {
  std::string name;
  Eigen::MatrixXd value;
  LeafKind kind = LeafKind::input;
};
inline LeafSpec param(std::string name, Eigen::MatrixXd v) {
  return {std::move(name), std::move(v), LeafKind::param};
}
inline LeafSpec input(std::string name, Eigen::MatrixXd v) {
  return {std::move(name), std::move(v), LeafKind::input};
}
inline LeafSpec constant(std::string name, Eigen::MatrixXd v) {
  return {std::move(name), std::move(v), LeafKind::constant};
}

struct GradientCheckReport {
  bool ok = true;
  double max_abs_error = 0;
  std::string message;  // every failure, one per line
  explicit operator bool() const { return ok; }
};

using GraphBuilder = std::function<Var<double>(Graph<double>&, const std::vector<Var<double>>&)>;

namespace detail {
template <class M>
double max_abs(const M& m) {
  return m.size() == 0 ? 0.0 : m.cwiseAbs().maxCoeff();
}
}  // namespace detail

// leaves: inputs and parameters the checker creates. external: parameters owned elsewhere (a
// layer's, through nn::parameters), checked like the created ones.
inline GradientCheckReport check_gradients(const GraphBuilder& build,
                                           const std::vector<LeafSpec>& leaf_specs,
                                           const std::vector<Slot<double>*>& external = {},
                                           GradientCheckOptions options = {}) {
  using Mat = Eigen::Matrix<double, Dynamic, Dynamic, Eigen::RowMajor>;
  GradientCheckReport report;
  std::ostringstream msg;
  auto fail = [&](const std::string& m) {
    report.ok = false;
    msg << m << "\n";
  };

  Graph<double> g;
  std::vector<Param<double>> params;
  params.reserve(leaf_specs.size());
  std::vector<Var<double>> vars;
  for (const LeafSpec& l : leaf_specs) {
    if (l.kind == LeafKind::param) {
      params.emplace_back(l.value.rows(), l.value.cols(), l.name);
      params.back().assign(l.value);
      vars.push_back(params.back().var());
    } else {
      vars.push_back(g.input(l.value.rows(), l.value.cols(),
                             l.kind == LeafKind::input ? GradMode::accumulate : GradMode::none,
                             l.name));
      vars.back().assign(l.value);
    }
  }
  const Var<double> out = build(g, vars);
  // External parameters join the list after the builder's leaves (the builder never sees them).
  std::vector<LeafSpec> leaves = leaf_specs;
  for (Slot<double>* s : external) {
    leaves.push_back({s->name.empty() ? "external" : s->name,
                      Eigen::MatrixXd(Eigen::Map<const Eigen::Matrix<double, Dynamic, Dynamic,
                                                                     Eigen::RowMajor>>(
                          s->value, s->rows, s->cols)),
                      LeafKind::param});
    vars.emplace_back(s);
  }

  std::mt19937_64 rng(options.seed);
  std::uniform_real_distribution<double> uni(-1.0, 1.0);
  Mat seed(out.rows(), out.cols());
  for (Index i = 0; i < seed.size(); ++i) seed.data()[i] = uni(rng);
  std::vector<Mat> prefill(leaves.size());
  for (std::size_t k = 0; k < leaves.size(); ++k) {
    prefill[k].resize(vars[k].rows(), vars[k].cols());
    if (leaves[k].kind == LeafKind::param) {
      prefill[k].setConstant(std::numeric_limits<double>::quiet_NaN());
    } else {
      for (Index i = 0; i < prefill[k].size(); ++i) prefill[k].data()[i] = uni(rng);
    }
    vars[k].grad() = prefill[k];
  }

  auto objective = [&] {
    g.forward();
    return (out.value().array() * seed.array()).sum();
  };
  objective();
  g.backward(out, seed);
  std::vector<Mat> analytic(leaves.size());
  for (std::size_t k = 0; k < leaves.size(); ++k) {
    analytic[k] = vars[k].grad();
    if (leaves[k].kind == LeafKind::input) analytic[k] -= prefill[k];
  }

  // Second pass: parameters must be overwritten, inputs added to, constants left alone.
  for (std::size_t k = 0; k < leaves.size(); ++k)
    if (leaves[k].kind == LeafKind::param)
      vars[k].grad().setConstant(std::numeric_limits<double>::infinity());
  g.forward();
  g.backward(out, seed);
  for (std::size_t k = 0; k < leaves.size(); ++k) {
    const std::string& name = leaves[k].name;
    const Mat got = vars[k].grad();
    switch (leaves[k].kind) {
      case LeafKind::param:
        if (!got.allFinite())
          fail(name + ": gradient entries left unwritten (NaN or inf prefill survived)");
        else if (detail::max_abs(got - analytic[k]) > 1e-12 * (1 + detail::max_abs(got)))
          fail(name + ": a second backward pass did not overwrite the gradient");
        break;
      case LeafKind::input: {
        const Mat want = prefill[k] + 2 * analytic[k];
        if (detail::max_abs(got - want) > 1e-9 * (1 + detail::max_abs(want)))
          fail(name + ": backward did not add to the existing gradient");
        break;
      }
      case LeafKind::constant:
        if (got != prefill[k]) fail(name + ": a constant input's gradient was written");
        break;
    }
  }

  // Central differences.
  for (std::size_t k = 0; k < leaves.size(); ++k) {
    if (leaves[k].kind == LeafKind::constant) continue;
    auto v = vars[k].value();
    for (Index i = 0; i < v.rows(); ++i)
      for (Index j = 0; j < v.cols(); ++j) {
        const double x0 = v(i, j);
        v(i, j) = x0 + options.eps;
        const double up = objective();
        v(i, j) = x0 - options.eps;
        const double down = objective();
        v(i, j) = x0;
        const double numeric = (up - down) / (2 * options.eps);
        const double a = analytic[k](i, j);
        const double err = std::abs(a - numeric);
        if (!std::isfinite(a) || !(err <= options.atol + options.rtol * std::abs(numeric))) {
          std::ostringstream m;
          m << leaves[k].name << "(" << i << "," << j << "): analytic " << a << ", numeric "
            << numeric;
          fail(m.str());
        }
        if (std::isfinite(err)) report.max_abs_error = std::max(report.max_abs_error, err);
      }
  }
  report.message = msg.str();
  return report;
}

}  // namespace odm::ad
