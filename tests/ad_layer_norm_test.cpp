// layer_norm: gradients in every operand, values against a direct computation, edge cases.
#include "support/test_support.hpp"

namespace odm::ad {
namespace {
using test::random_matrix;
using V = std::vector<Var<double>>;

TEST(LayerNorm, GradientsInInputGainAndBias) {
  ODM_EXPECT_GRADIENTS(
      [](Graph<double>& g, const V& v) { return g.let(layer_norm(v[0], v[1], v[2])); },
      (std::vector{input("x", random_matrix(5, 7, 1, -2, 2)),
                   param("gain", random_matrix(1, 7, 2, 0.5, 1.5)),
                   param("bias", random_matrix(1, 7, 3))}));
}

TEST(LayerNorm, LazyInputAndLargeOffset) {
  ODM_EXPECT_GRADIENTS(
      [](Graph<double>& g, const V& v) {
        return g.let(tanh(layer_norm(v[0] + v[1] * 3.0, v[2], v[3], 1e-3)));
      },
      (std::vector{param("x", random_matrix(4, 6, 4)), input("r", random_matrix(4, 6, 5)),
                   param("gain", random_matrix(1, 6, 6)), param("bias", random_matrix(1, 6, 7))}));
  Eigen::MatrixXd far = random_matrix(3, 8, 8).array() + 500.0;
  ODM_EXPECT_GRADIENTS(
      [](Graph<double>& g, const V& v) { return g.let(layer_norm(v[0], v[1], v[2])); },
      (std::vector{input("x", far), param("gain", random_matrix(1, 8, 9)),
                   param("bias", random_matrix(1, 8, 10))}));
}

TEST(LayerNorm, ValuesMatchDirectComputation) {
  const Eigen::MatrixXd x = random_matrix(6, 5, 11, -3, 3);
  const Eigen::RowVectorXd gain = random_matrix(1, 5, 12), bias = random_matrix(1, 5, 13);
  Graph<double> g;
  auto in = g.input(6, 5);
  Param<double> pg(1, 5), pb(1, 5);
  in.assign(x);
  pg.assign(gain);
  pb.assign(bias);
  auto y = g.let(layer_norm(in, pg, pb, 1e-5));
  g.forward();
  for (Index i = 0; i < 6; ++i) {
    const double mu = x.row(i).mean();
    const double var = (x.row(i).array() - mu).square().mean();
    for (Index j = 0; j < 5; ++j)
      EXPECT_NEAR(y.value()(i, j), (x(i, j) - mu) / std::sqrt(var + 1e-5) * gain(j) + bias(j),
                  1e-12);
  }
}

TEST(LayerNorm, ConstantRowIsFinite) {
  Graph<float> g;
  auto in = g.input(2, 4);
  Param<float> pg(1, 4), pb(1, 4);
  pg.value().setOnes();
  in.assign(Eigen::MatrixXf::Constant(2, 4, 3.0f));
  auto y = g.let(sum(layer_norm(in, pg, pb)));
  g.forward();
  g.backward(y);
  EXPECT_TRUE(pg.grad().allFinite());
  EXPECT_FLOAT_EQ(y.value()(0, 0), 0.0f);
}

TEST(LayerNorm, OneColumnOneRowAndEmptyBatch) {
  ODM_EXPECT_GRADIENTS(
      [](Graph<double>& g, const V& v) { return g.let(layer_norm(v[0], v[1], v[2])); },
      (std::vector{input("x", random_matrix(1, 3, 14)), param("gain", random_matrix(1, 3, 15)),
                   param("bias", random_matrix(1, 3, 16))}));
  ODM_EXPECT_GRADIENTS(
      [](Graph<double>& g, const V& v) { return g.let(layer_norm(v[0], v[1], v[2])); },
      (std::vector{input("x", random_matrix(3, 1, 17)), param("gain", random_matrix(1, 1, 18)),
                   param("bias", random_matrix(1, 1, 19))}));
  ODM_EXPECT_GRADIENTS(
      [](Graph<double>& g, const V& v) { return g.let(layer_norm(v[0], v[1], v[2])); },
      (std::vector{input("x", Eigen::MatrixXd(0, 3)), param("gain", random_matrix(1, 3, 20)),
                   param("bias", random_matrix(1, 3, 21))}));
}

TEST(LayerNorm, RejectsBadOperands) {
  Graph<double> g;
  auto x = g.input(4, 6);
  Param<double> g6(1, 6), g5(1, 5), b2(2, 6);
  EXPECT_THROW((void)layer_norm(x, g5, g6), ShapeError);
  EXPECT_THROW((void)layer_norm(x, g6, b2), ShapeError);
  EXPECT_THROW((void)layer_norm(x, g6, g6, 0.0), ValueError);
  Param<double> empty(1, 0);
  EXPECT_THROW((void)layer_norm(g.input(4, 0), empty, empty), ShapeError);
}

}  // namespace
}  // namespace odm::ad
