// exp, log, tanh, sigmoid: gradients, values, and composition with lazy nodes.
#include "support/test_support.hpp"

namespace odm::ad {
namespace {
using test::random_matrix;
using V = std::vector<Var<double>>;

TEST(Transcendental, ExpGradient) {
  ODM_EXPECT_GRADIENTS([](Graph<double>& g, const V& v) { return g.let(exp(v[0] * 2.0)); },
                       std::vector{param("x", random_matrix(4, 5, 1))});
}

TEST(Transcendental, LogGradient) {
  ODM_EXPECT_GRADIENTS([](Graph<double>& g, const V& v) { return g.let(log(v[0] + 0.1)); },
                       std::vector{param("x", random_matrix(4, 5, 2, 0.2, 3.0))});
}

TEST(Transcendental, TanhGradient) {
  ODM_EXPECT_GRADIENTS([](Graph<double>& g, const V& v) { return g.let(tanh(v[0] + v[1])); },
                       (std::vector{param("x", random_matrix(6, 3, 3, -2, 2)),
                                    input("y", random_matrix(6, 3, 4))}));
}

TEST(Transcendental, SigmoidGradient) {
  ODM_EXPECT_GRADIENTS([](Graph<double>& g, const V& v) { return g.let(sigmoid(v[0])); },
                       std::vector{param("x", random_matrix(3, 7, 5, -4, 4))});
}

TEST(Transcendental, NestedInsideOneStatement) {
  // A stored node in the middle of a statement keeps its own slot and is propagated once.
  ODM_EXPECT_GRADIENTS(
      [](Graph<double>& g, const V& v) { return g.let(mul(tanh(v[0]), exp(v[1])) + sigmoid(v[0])); },
      (std::vector{param("x", random_matrix(3, 3, 6)), input("y", random_matrix(3, 3, 7))}));
}

TEST(Transcendental, ValuesMatchTheStandardLibrary) {
  Graph<float> g;
  auto x = g.input(2, 3);
  Eigen::MatrixXf xv(2, 3);
  xv << -3.0f, -0.5f, 0.0f, 0.25f, 2.0f, 8.0f;
  x.assign(xv);
  auto e = g.let(exp(x)), t = g.let(tanh(x)), s = g.let(sigmoid(x)), l = g.let(log(exp(x)));
  g.forward();
  for (Index i = 0; i < 2; ++i)
    for (Index j = 0; j < 3; ++j) {
      const float v = xv(i, j);
      EXPECT_NEAR(e.value()(i, j), std::exp(v), 1e-6f * std::exp(v));
      EXPECT_NEAR(t.value()(i, j), std::tanh(v), 1e-6f);
      EXPECT_NEAR(s.value()(i, j), 1.0f / (1.0f + std::exp(-v)), 1e-6f);
      EXPECT_NEAR(l.value()(i, j), v, 1e-5f);
    }
}

TEST(Transcendental, OneByOneAndEmpty) {
  ODM_EXPECT_GRADIENTS([](Graph<double>& g, const V& v) { return g.let(tanh(exp(v[0]))); },
                       std::vector{param("x", random_matrix(1, 1, 8))});
  ODM_EXPECT_GRADIENTS([](Graph<double>& g, const V& v) { return g.let(sigmoid(v[0])); },
                       std::vector{param("x", Eigen::MatrixXd(2, 0))});
}

}  // namespace
}  // namespace odm::ad
