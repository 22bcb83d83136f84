// Layers: gradient checks in double through their own parameters, shapes, names, init.
#include "odm/nn/init.hpp"
#include "odm/nn/mlp.hpp"
#include "support/module_slots.hpp"
#include "support/test_support.hpp"

namespace odm::nn {
namespace {
using ad::Graph;
using ad::Var;
using V = std::vector<Var<double>>;


TEST(Linear, GradientAndPyTorchLayout) {
  std::mt19937_64 rng(1);
  Linear<double> lin(4, 3);
  lin.reset(rng);
  EXPECT_EQ(lin.weight.rows(), 3);  // out x in, as torch.nn.Linear.weight
  EXPECT_EQ(lin.weight.cols(), 4);
  const auto r = ad::check_gradients([&](Graph<double>& g, const V& v) { return g.let(lin(v[0])); },
                                     {ad::input("x", test::random_matrix(5, 4, 2))}, test::module_slots(lin));
  EXPECT_TRUE(r.ok) << r.message;
}

TEST(Linear, StaticWidthsAndInit) {
  Linear<float, 8, 16> lin;
  static_assert(decltype(lin.weight)::RowsAtCompileTime == 16);
  std::mt19937_64 rng(3);
  lin.reset(rng);
  const float bound = 1.0f / std::sqrt(8.0f);
  EXPECT_LE(lin.weight.value().cwiseAbs().maxCoeff(), bound);
  EXPECT_GT(lin.weight.value().cwiseAbs().maxCoeff(), 0.5f * bound);
  Graph<float> g;
  auto x = g.input<ad::Dynamic, 8>(3, 8);
  auto y = g.let(lin(x));
  static_assert(decltype(y)::ColsAtCompileTime == 16);
}

TEST(LayerNormLayer, GradientAndDefaults) {
  LayerNorm<double> ln(6);
  EXPECT_EQ(ln.weight.value(), Eigen::RowVectorXd::Ones(6));
  EXPECT_EQ(ln.bias.value(), Eigen::RowVectorXd::Zero(6));
  ln.weight.assign(test::random_matrix(1, 6, 4));
  ln.bias.assign(test::random_matrix(1, 6, 5));
  const auto r = ad::check_gradients([&](Graph<double>& g, const V& v) { return g.let(ln(v[0])); },
                                     {ad::input("x", test::random_matrix(4, 6, 6))}, test::module_slots(ln));
  EXPECT_TRUE(r.ok) << r.message;
}

TEST(Mlp, GradientThroughEveryLayer) {
  for (Activation act : {Activation::relu, Activation::tanh}) {
    std::mt19937_64 rng(7);
    Mlp<double> mlp({3, 5, 4, 2}, act);
    mlp.reset(rng);
    const auto r = ad::check_gradients([&](Graph<double>& g, const V& v) { return mlp(g, v[0]); },
                                       {ad::input("x", test::random_matrix(6, 3, 8))}, test::module_slots(mlp));
    EXPECT_TRUE(r.ok) << r.message;
  }
}

TEST(Mlp, ParameterNamesFollowStateDictPaths) {
  Mlp<float> mlp({3, 5, 2});
  std::vector<std::string> names;
  for (auto& p : parameters<float>(mlp)) names.push_back(p.name);
  EXPECT_EQ(names, (std::vector<std::string>{"linears.0.weight", "linears.0.bias", "norms.0.weight",
                                             "norms.0.bias", "linears.1.weight", "linears.1.bias"}));
  Graph<float> g;
  EXPECT_THROW((void)mlp(g, g.input(2, 4)), ShapeError);
  EXPECT_THROW(Mlp<float>({3}), ShapeError);
}

}  // namespace
}  // namespace odm::nn

TEST(Init, OrthogonalRowsOrColumnsAreOrthonormalTimesGain) {
  std::mt19937_64 rng(3);
  odm::ad::Param<double> tall(7, 3), wide(3, 7);
  odm::nn::init::orthogonal(tall, 2.0, rng);
  odm::nn::init::orthogonal(wide, 0.5, rng);
  const Eigen::MatrixXd tt = tall.value().transpose() * tall.value();
  const Eigen::MatrixXd ww = wide.value() * wide.value().transpose();
  EXPECT_LT((tt - 4.0 * Eigen::MatrixXd::Identity(3, 3)).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_LT((ww - 0.25 * Eigen::MatrixXd::Identity(3, 3)).cwiseAbs().maxCoeff(), 1e-12);
}
