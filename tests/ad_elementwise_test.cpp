// Gradient checks and values of the lazy elementwise nodes.
#include "support/test_support.hpp"

namespace odm::ad {
namespace {
using test::away_from;
using test::random_matrix;
using V = std::vector<Var<double>>;

TEST(Elementwise, AddSubGradients) {
  ODM_EXPECT_GRADIENTS([](Graph<double>& g, const V& v) { return g.let(v[0] + v[1] - v[2]); },
                       (std::vector{input("a", random_matrix(3, 4, 1)),
                                    param("b", random_matrix(3, 4, 2)),
                                    input("c", random_matrix(3, 4, 3))}));
}

TEST(Elementwise, MulAndScaleGradients) {
  ODM_EXPECT_GRADIENTS(
      [](Graph<double>& g, const V& v) { return g.let(mul(v[0], v[1]) * 2.5 + 1.0); },
      (std::vector{input("a", random_matrix(4, 3, 4)), param("b", random_matrix(4, 3, 5))}));
}

TEST(Elementwise, NegationShiftAndDivision) {
  ODM_EXPECT_GRADIENTS(
      [](Graph<double>& g, const V& v) { return g.let(3.0 - (-v[0]) / 4.0 - 1.0); },
      std::vector{param("a", random_matrix(2, 5, 6))});
}

TEST(Elementwise, SameLeafTwice) {
  // x*x: both branches accumulate into one slot (assign, then add).
  ODM_EXPECT_GRADIENTS([](Graph<double>& g, const V& v) { return g.let(mul(v[0], v[0]) + v[0]); },
                       std::vector{param("x", random_matrix(3, 3, 7))});
}

TEST(Elementwise, ReluGradient) {
  ODM_EXPECT_GRADIENTS([](Graph<double>& g, const V& v) { return g.let(relu(v[0])); },
                       std::vector{param("x", away_from(random_matrix(5, 4, 8), {0.0}))});
}

TEST(Elementwise, SquareGradient) {
  ODM_EXPECT_GRADIENTS([](Graph<double>& g, const V& v) { return g.let(square(v[0] - v[1])); },
                       (std::vector{param("x", random_matrix(3, 2, 9)),
                                    input("y", random_matrix(3, 2, 10))}));
}

TEST(Elementwise, ClampGradientAndValue) {
  const Eigen::MatrixXd x = away_from(random_matrix(6, 5, 11, -2, 2), {-0.5, 0.75});
  ODM_EXPECT_GRADIENTS([](Graph<double>& g, const V& v) { return g.let(clamp(v[0], -0.5, 0.75)); },
                       std::vector{param("x", x)});
  Graph<double> g;
  auto in = g.input(6, 5);
  in.assign(x);
  auto y = g.let(clamp(in, -0.5, 0.75));
  g.forward();
  EXPECT_TRUE(y.value().isApprox(x.cwiseMax(-0.5).cwiseMin(0.75)));
}

TEST(Elementwise, MinMaxGradients) {
  const Eigen::MatrixXd a = random_matrix(4, 4, 12), b = random_matrix(4, 4, 13);
  ODM_EXPECT_GRADIENTS([](Graph<double>& g, const V& v) { return g.let(min(v[0], v[1])); },
                       (std::vector{param("a", a), input("b", b)}));
  ODM_EXPECT_GRADIENTS([](Graph<double>& g, const V& v) { return g.let(max(v[0], v[1])); },
                       (std::vector{param("a", a), input("b", b)}));
}

TEST(Elementwise, MinMaxTiesSplitTheGradient) {
  Graph<double> g;
  auto a = g.input(1, 2, GradMode::accumulate), b = g.input(1, 2, GradMode::accumulate);
  a.assign(Eigen::RowVector2d(1.0, 2.0));
  b.assign(Eigen::RowVector2d(1.0, 3.0));
  auto y = g.let(sum(min(a, b)));
  g.forward();
  g.backward(y);
  EXPECT_EQ(a.grad(), Eigen::RowVector2d(0.5, 1.0));
  EXPECT_EQ(b.grad(), Eigen::RowVector2d(0.5, 0.0));
}

TEST(Elementwise, PpoClippedObjectiveComposes) {
  // min(r A, clamp(r, 1 - e, 1 + e) A), the shape PPO uses.
  const Eigen::MatrixXd r = away_from(random_matrix(8, 1, 14, 0.7, 1.3), {0.9, 1.1});
  ODM_EXPECT_GRADIENTS(
      [](Graph<double>& g, const V& v) {
        return g.let(min(mul(v[0], v[1]), mul(clamp(v[0], 0.9, 1.1), v[1])));
      },
      (std::vector{param("ratio", r), constant("advantage", random_matrix(8, 1, 15))}));
}

TEST(Elementwise, OneByOneAndEmpty) {
  ODM_EXPECT_GRADIENTS([](Graph<double>& g, const V& v) { return g.let(mul(v[0], v[1]) + v[0]); },
                       (std::vector{param("a", random_matrix(1, 1, 16)),
                                    input("b", random_matrix(1, 1, 17))}));
  ODM_EXPECT_GRADIENTS([](Graph<double>& g, const V& v) { return g.let(relu(v[0] + v[1])); },
                       (std::vector{param("a", Eigen::MatrixXd(0, 3)),
                                    input("b", Eigen::MatrixXd(0, 3))}));
}

TEST(Elementwise, ShapeMismatchNamesOpAndShapes) {
  Graph<double> g;
  auto a = g.input(3, 4), b = g.input(4, 3);
  try {
    (void)(a + b);
    FAIL() << "no exception";
  } catch (const ShapeError& e) {
    EXPECT_STREQ(e.what(), "odm::ad::add: operand shapes differ (3x4 and 4x3)");
  }
  EXPECT_THROW((void)mul(a, b), ShapeError);
  EXPECT_THROW((void)clamp(a, 1.0, -1.0), ValueError);
}

TEST(Elementwise, CompileTimeShapesFlowThrough) {
  Graph<float> g;
  auto a = g.input<Dynamic, 8>(5, 8);
  auto b = g.input<Dynamic, 8>(5, 8);
  auto c = g.let(relu(a + b));
  static_assert(decltype(c)::ColsAtCompileTime == 8);
  static_assert(decltype(c)::RowsAtCompileTime == Dynamic);
  Var<float> dynamic = c;  // widening is implicit
  EXPECT_EQ(dynamic.cols(), 8);
  EXPECT_THROW((void)(shape_cast<Dynamic, 7>(dynamic)), ShapeError);
}

}  // namespace
}  // namespace odm::ad
