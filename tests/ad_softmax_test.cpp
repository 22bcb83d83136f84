// softmax and log_softmax: gradients, masks (boolean, additive, all-masked rows, repeated mask
// rows) and large inputs, with values checked against a direct double-precision computation.
#include <cmath>
#include <limits>

#include "support/test_support.hpp"

namespace odm::ad {
namespace {
using test::random_matrix;
using V = std::vector<Var<double>>;
constexpr double kInf = std::numeric_limits<double>::infinity();

// Reference: masked entries are those with keep false or x = -inf.
Eigen::MatrixXd reference(const Eigen::MatrixXd& x, const Eigen::Array<bool, -1, -1>& keep,
                          bool log) {
  Eigen::MatrixXd y = Eigen::MatrixXd::Zero(x.rows(), x.cols());
  for (Index i = 0; i < x.rows(); ++i) {
    double mx = -kInf;
    for (Index j = 0; j < x.cols(); ++j)
      if (keep(i, j) && x(i, j) != -kInf) mx = std::max(mx, x(i, j));
    if (mx == -kInf) continue;
    double s = 0;
    for (Index j = 0; j < x.cols(); ++j)
      if (keep(i, j) && x(i, j) != -kInf) s += std::exp(x(i, j) - mx);
    for (Index j = 0; j < x.cols(); ++j)
      if (keep(i, j) && x(i, j) != -kInf)
        y(i, j) = log ? x(i, j) - mx - std::log(s) : std::exp(x(i, j) - mx) / s;
  }
  return y;
}

Eigen::Array<bool, -1, -1> mask_pattern(Index r, Index c) {
  Eigen::Array<bool, -1, -1> m(r, c);
  for (Index i = 0; i < r; ++i)
    for (Index j = 0; j < c; ++j) m(i, j) = (i + 2 * j) % 3 != 0;
  m.row(1).setConstant(false);  // an all-masked row
  return m;
}

TEST(Softmax, PlainGradients) {
  ODM_EXPECT_GRADIENTS([](Graph<double>& g, const V& v) { return g.let(softmax(v[0])); },
                       std::vector{param("x", random_matrix(4, 6, 1, -3, 3))});
  ODM_EXPECT_GRADIENTS([](Graph<double>& g, const V& v) { return g.let(log_softmax(v[0])); },
                       std::vector{param("x", random_matrix(4, 6, 2, -3, 3))});
}

TEST(Softmax, BooleanMaskGradientsWithAllMaskedRow) {
  for (bool log : {false, true}) {
    GraphBuilder build = [log](Graph<double>& g, const V& v) {
      Mask m = g.mask(4, 5);
      m.assign(mask_pattern(4, 5));
      return log ? g.let(log_softmax(v[0], m)) : g.let(softmax(v[0], m));
    };
    ODM_EXPECT_GRADIENTS(build, std::vector{param("x", random_matrix(4, 5, 3, -2, 2))});
  }
}

TEST(Softmax, MaskedValuesMatchReference) {
  const Eigen::MatrixXd x = random_matrix(4, 5, 4, -5, 5);
  const auto keep = mask_pattern(4, 5);
  for (bool log : {false, true}) {
    Graph<double> g;
    auto in = g.input(4, 5);
    in.assign(x);
    Mask m = g.mask(4, 5);
    m.assign(keep);
    auto y = log ? g.let(log_softmax(in, m)) : g.let(softmax(in, m));
    g.forward();
    EXPECT_TRUE(y.value().allFinite());
    EXPECT_LT((y.value() - reference(x, keep, log)).cwiseAbs().maxCoeff(), 1e-12);
    EXPECT_EQ(y.value().row(1), Eigen::RowVectorXd::Zero(5));  // all masked: zeros, not NaN
  }
}

TEST(Softmax, AdditiveMaskOfMinusInfinity) {
  Eigen::MatrixXd additive = Eigen::MatrixXd::Zero(3, 4);
  additive(0, 1) = -kInf;
  additive.row(2).setConstant(-kInf);  // all masked
  const Eigen::MatrixXd x = random_matrix(3, 4, 5);
  for (bool log : {false, true}) {
    GraphBuilder build = [log](Graph<double>& g, const V& v) {
      return log ? g.let(log_softmax(v[0] + v[1])) : g.let(softmax(v[0] + v[1]));
    };
    ODM_EXPECT_GRADIENTS(build, (std::vector{param("x", x), constant("mask", additive)}));
    Graph<double> g;
    auto in = g.input(3, 4), m = g.input(3, 4);
    in.assign(x);
    m.assign(additive);
    auto y = log ? g.let(log_softmax(in + m)) : g.let(softmax(in + m));
    g.forward();
    Eigen::Array<bool, -1, -1> all = Eigen::Array<bool, -1, -1>::Constant(3, 4, true);
    EXPECT_TRUE(y.value().allFinite());
    EXPECT_LT((y.value() - reference(x + additive, all, log)).cwiseAbs().maxCoeff(), 1e-12);
  }
}

TEST(Softmax, LargeInputsAreStable) {
  const Eigen::MatrixXd x = random_matrix(3, 8, 6, -1, 1) * 1e4;
  for (bool log : {false, true}) {
    Graph<double> g;
    auto in = g.input(3, 8);
    in.assign(x);
    auto y = log ? g.let(log_softmax(in)) : g.let(softmax(in));
    g.forward();
    EXPECT_TRUE(y.value().allFinite());
    Eigen::Array<bool, -1, -1> all = Eigen::Array<bool, -1, -1>::Constant(3, 8, true);
    EXPECT_LT((y.value() - reference(x, all, log)).cwiseAbs().maxCoeff(), 1e-9);
  }
  // Gradients far from zero: softmax is shift invariant, so the check is as tight as near zero.
  Eigen::MatrixXd shifted = random_matrix(3, 5, 7, -2, 2).array() + 1000.0;
  ODM_EXPECT_GRADIENTS([](Graph<double>& g, const V& v) { return g.let(softmax(v[0])); },
                       std::vector{param("x", shifted)});
  ODM_EXPECT_GRADIENTS([](Graph<double>& g, const V& v) { return g.let(log_softmax(v[0])); },
                       std::vector{param("x", shifted)});
}

TEST(Softmax, FloatLargeInputs) {
  Graph<float> g;
  auto in = g.input(2, 4);
  Eigen::MatrixXf x(2, 4);
  x << 80.f, 90.f, 100.f, 1e30f, -1e30f, 0.f, 3.f, 88.f;
  in.assign(x);
  auto y = g.let(softmax(in)), l = g.let(log_softmax(in));
  g.forward();
  EXPECT_TRUE(y.value().allFinite());
  EXPECT_TRUE(l.value().allFinite());
  EXPECT_FLOAT_EQ(y.value()(0, 3), 1.0f);
  EXPECT_NEAR(y.value().row(1).sum(), 1.0f, 1e-6f);
}

TEST(Softmax, MaskRowsRepeat) {
  // One 3x3 causal mask serves two stacked 3-query blocks.
  Eigen::Array<bool, -1, -1> causal(3, 3);
  causal << true, false, false, true, true, false, true, true, true;
  GraphBuilder build = [causal](Graph<double>& g, const V& v) {
    Mask m = g.mask(3, 3);
    m.assign(causal);
    return g.let(softmax(v[0], m));
  };
  ODM_EXPECT_GRADIENTS(build, std::vector{param("scores", random_matrix(6, 3, 8))});
  Graph<double> g;
  auto in = g.input(6, 3);
  const Eigen::MatrixXd x = random_matrix(6, 3, 9);
  in.assign(x);
  Mask m = g.mask(3, 3);
  m.assign(causal);
  auto y = g.let(softmax(in, m));
  g.forward();
  Eigen::Array<bool, -1, -1> full(6, 3);
  full << causal, causal;
  EXPECT_LT((y.value() - reference(x, full, false)).cwiseAbs().maxCoeff(), 1e-12);
}

TEST(Softmax, OneByOneAndEmpty) {
  ODM_EXPECT_GRADIENTS([](Graph<double>& g, const V& v) { return g.let(log_softmax(v[0])); },
                       std::vector{param("x", random_matrix(1, 1, 10))});
  ODM_EXPECT_GRADIENTS([](Graph<double>& g, const V& v) { return g.let(softmax(v[0])); },
                       std::vector{param("x", Eigen::MatrixXd(0, 4))});
  ODM_EXPECT_GRADIENTS([](Graph<double>& g, const V& v) { return g.let(softmax(v[0])); },
                       std::vector{param("x", Eigen::MatrixXd(3, 0))});
}

TEST(Softmax, BadMaskShape) {
  Graph<double> g;
  auto x = g.input(6, 4);
  EXPECT_THROW((void)softmax(x, g.mask(6, 3)), ShapeError);
  EXPECT_THROW((void)softmax(x, g.mask(4, 4)), ShapeError);  // 4 does not divide 6
  EXPECT_NO_THROW((void)softmax(x, g.mask(2, 4)));
}

}  // namespace
}  // namespace odm::ad
