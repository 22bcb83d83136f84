// Parameter utilities: init rules by name, counting, freezing a sub-module, zeroing gradients.
#include <cmath>

#include "odm/ad/ops/mse.hpp"
#include "odm/nn/mlp.hpp"
#include "odm/nn/parameters.hpp"
#include "odm/optim/adam.hpp"
#include "support/error_of.hpp"
#include "support/test_support.hpp"

namespace odm::nn {
namespace {

// An SB3-shaped actor-critic: 64-64 tanh trunks, an action head and a value head.
struct Policy {
  Linear<double> hidden0{5, 8}, hidden1{8, 8}, action{8, 2}, value{8, 1};
  template <class F>
  void visit(F&& f) {
    f("hidden0", hidden0);
    f("hidden1", hidden1);
    f("action", action);
    f("value", value);
  }
};

// An ODM-shaped model: per-body embedders and a projector MLP whose last layer is small.
struct Odm {
  std::vector<Linear<double>> embedders;
  Mlp<double> projector{{6, 7, 3}};
  Odm() {
    embedders.emplace_back(2, 6);
    embedders.emplace_back(3, 6);
  }
  template <class F>
  void visit(F&& f) {
    for (std::size_t i = 0; i < embedders.size(); ++i) f("embedders." + std::to_string(i), embedders[i]);
    f("projector", projector);
  }
};

double orthogonality_error(const Eigen::MatrixXd& w, double gain) {
  const Eigen::MatrixXd g = w.rows() >= w.cols() ? Eigen::MatrixXd(w.transpose() * w)
                                                 : Eigen::MatrixXd(w * w.transpose());
  return (g - gain * gain * Eigen::MatrixXd::Identity(g.rows(), g.cols())).cwiseAbs().maxCoeff();
}

TEST(NameMatches, GlobOverDottedNames) {
  EXPECT_TRUE(name_matches("*.weight", "blocks.0.attn.q.weight"));
  EXPECT_TRUE(name_matches("*", "a"));
  EXPECT_TRUE(name_matches("blocks.*.bias", "blocks.12.bias"));
  EXPECT_TRUE(name_matches("a*b*c", "aXXbYYc"));
  EXPECT_FALSE(name_matches("*.weight", "weight"));
  EXPECT_FALSE(name_matches("blocks.1.*", "blocks.10.bias"));
  EXPECT_FALSE(name_matches("action.weight", "action.weights"));
  EXPECT_TRUE(under_prefix("linears.1", "linears.1.weight"));
  EXPECT_FALSE(under_prefix("linears.1", "linears.10.weight"));
  EXPECT_TRUE(under_prefix("", "x"));
}

TEST(Initialize, StableBaselinesRuleInOneLine) {
  Policy p;
  std::mt19937_64 rng(1);
  p.hidden0.bias.value().setOnes();
  initialize(p, rng, {{"*.weight", Init::orthogonal(std::sqrt(2.0))},
                      {"action.weight", Init::orthogonal(0.01)},
                      {"value.weight", Init::orthogonal(1.0)},
                      {"*.bias", Init::constant(0)}});
  EXPECT_LT(orthogonality_error(p.hidden0.weight.value(), std::sqrt(2.0)), 1e-12);
  EXPECT_LT(orthogonality_error(p.hidden1.weight.value(), std::sqrt(2.0)), 1e-12);
  EXPECT_LT(orthogonality_error(p.action.weight.value(), 0.01), 1e-12);
  EXPECT_LT(orthogonality_error(p.value.weight.value(), 1.0), 1e-12);
  for (auto* b : {&p.hidden0.bias, &p.hidden1.bias, &p.action.bias}) EXPECT_EQ(b->value().cwiseAbs().maxCoeff(), 0.0);
  EXPECT_EQ(p.value.bias.value()(0, 0), 0.0);
}

TEST(Initialize, OdmRuleInOneLineLeavesOthersAlone) {
  Odm m;
  m.projector.visit([](std::string_view name, auto& layer) {
    if (name == "norms.0") layer.weight.value().setConstant(3.0);  // marker: no rule matches it
  });
  std::mt19937_64 rng(2);
  initialize(m, rng, {{"embedders.*", Init::uniform(0.1)},
                      {"projector.linears.1.weight", Init::uniform(0.01)},
                      {"projector.linears.1.bias", Init::constant(0)}});
  for (auto& e : m.embedders) {
    EXPECT_LE(e.weight.value().cwiseAbs().maxCoeff(), 0.1);
    EXPECT_GT(e.weight.value().cwiseAbs().maxCoeff(), 0.03);
    EXPECT_LE(e.bias.value().cwiseAbs().maxCoeff(), 0.1);
  }
  for (auto& p : parameters<double>(m)) {
    const auto v = Eigen::Map<Eigen::ArrayXd>(p.slot->value, p.size());
    if (p.name == "projector.linears.1.weight") {
      EXPECT_LE(v.abs().maxCoeff(), 0.01);
      EXPECT_GT(v.abs().maxCoeff(), 0.003);
    } else if (p.name == "projector.linears.1.bias") {
      EXPECT_EQ(v.abs().maxCoeff(), 0.0);
    } else if (p.name == "projector.norms.0.weight") {
      EXPECT_TRUE((v == 3.0).all());
    } else if (p.name == "projector.linears.0.weight") {
      EXPECT_TRUE((v == 0.0).all());  // untouched zeros
    }
  }
}

TEST(Initialize, TorchDefaultReproducesLayerResets) {
  Mlp<double> a({4, 6, 3}), b({4, 6, 3});
  std::mt19937_64 r1(9), r2(9);
  a.reset(r1);  // nn.Linear's default (weight then bias, layer by layer) and LayerNorm's 1 and 0
  b.visit([](std::string_view, auto& layer) { layer.weight.value().setConstant(5.0); });
  initialize(b, r2, Init::torch_default());
  auto pa = parameters<double>(a), pb = parameters<double>(b);
  ASSERT_EQ(pa.size(), pb.size());
  for (std::size_t i = 0; i < pa.size(); ++i)
    for (Index k = 0; k < pa[i].size(); ++k)
      EXPECT_EQ(pa[i].slot->value[k], pb[i].slot->value[k]) << pa[i].name;
  // the bias took its bound from its weight's 4 inputs, not from its own 6 entries
  Linear<double> lin(100, 6);
  initialize(lin, r2, Init::torch_default());
  EXPECT_LE(lin.bias.value().cwiseAbs().maxCoeff(), 0.1);
}

struct LonelyBias {
  ad::Param<double, 1, ad::Dynamic> bias{1, 4};
  template <class F>
  void visit(F&& f) {
    f("bias", bias);
  }
};

TEST(Initialize, ErrorsNameThePatternAndChangeNothing) {
  Policy p;
  std::mt19937_64 rng(3);
  const std::string e = test::error_of([&] { initialize(p, rng, {{"*.weight", Init::constant(1)}, {"actor.*", Init::constant(2)}}); });
  EXPECT_NE(e.find("'actor.*' matches no parameter"), std::string::npos) << e;
  EXPECT_EQ(p.hidden0.weight.value().cwiseAbs().maxCoeff(), 0.0);
  LonelyBias lonely;
  const std::string e2 = test::error_of([&] { initialize(lonely, rng, Init::torch_default()); });
  EXPECT_NE(e2.find("no PyTorch default for 'bias'"), std::string::npos) << e2;
}

TEST(Parameters, CountAndTrainableCount) {
  Policy p;
  EXPECT_EQ(count_parameters(p), (5 * 8 + 8) + (8 * 8 + 8) + (8 * 2 + 2) + (8 + 1));
  freeze(p, "hidden1");
  EXPECT_EQ(count_trainable_parameters(p), count_parameters(p) - (8 * 8 + 8));
  unfreeze(p);
  EXPECT_EQ(count_trainable_parameters(p), count_parameters(p));
}

TEST(Freeze, PrefixIsASubModuleNotAStringPrefix) {
  Mlp<double> m({2, 3, 3, 3, 3, 3, 3, 3, 3, 3, 3, 3, 1});  // linears.0 .. linears.11
  freeze(m, "linears.1");
  for (auto& p : parameters<double>(m))
    EXPECT_EQ(p.frozen(), p.name.rfind("linears.1.", 0) == 0) << p.name;
  freeze(m, "linears.10.bias");
  unfreeze(m, "linears.1");
  for (auto& p : parameters<double>(m)) EXPECT_EQ(p.frozen(), p.name == "linears.10.bias") << p.name;
  const std::string e = test::error_of([&] { freeze(m, "linear.1"); });
  EXPECT_NE(e.find("freeze: 'linear.1' names no parameter or sub-module"), std::string::npos) << e;
  EXPECT_THROW(unfreeze(m, "linears.12"), ValueError);
}

// A frozen sub-module gets no gradient; Adam leaves its value, moments and step alone, and
// unfreezing resumes it where it was.
TEST(Freeze, FrozenSubModuleIsUntouchedByBackwardAndAdam) {
  Policy p;
  std::mt19937_64 rng(4);
  initialize(p, rng, Init::torch_default());
  ad::Graph<double> g;
  auto x = g.input(6, 5);
  auto y = g.input(6, 2);
  x.assign(test::random_matrix(6, 5, 5));
  y.assign(test::random_matrix(6, 2, 6));
  auto h0 = g.let(ad::tanh(p.hidden0(x)));
  auto h1 = g.let(ad::tanh(p.hidden1(h0)));
  auto loss = g.let(ad::mse(p.action(h1), y));
  auto params = parameters<double>(p);
  optim::AdamW<double> adam(params, {.lr = 0.01, .weight_decay = 0.01});
  g.forward();
  g.backward(loss);
  adam.step();

  freeze(p, "hidden1");
  p.hidden1.weight.grad().setConstant(7.0);  // a stale value backward must not touch
  const Eigen::MatrixXd w_before = p.hidden1.weight.value();
  const auto st_before = adam.state("hidden1.weight");
  const Eigen::MatrixXd w0_before = p.hidden0.weight.value();
  for (int i = 0; i < 3; ++i) {
    g.forward();
    g.backward(loss);
    adam.step();
  }
  EXPECT_EQ(p.hidden1.weight.grad(), Eigen::MatrixXd::Constant(8, 8, 7.0));
  EXPECT_EQ(p.hidden1.weight.value(), w_before);
  const auto& st = adam.state("hidden1.weight");
  EXPECT_EQ(st.step, 1);
  EXPECT_TRUE((st.exp_avg == st_before.exp_avg).all());
  EXPECT_TRUE((st.exp_avg_sq == st_before.exp_avg_sq).all());
  EXPECT_EQ(adam.state("hidden0.weight").step, 4);
  EXPECT_GT((p.hidden0.weight.value() - w0_before).cwiseAbs().maxCoeff(), 0.0);
  // In no graph at all (the value head is not in this loss): not frozen, but untouched, so
  // AdamW leaves it alone too (docs/design/0040).
  EXPECT_EQ(adam.state("value.weight").step, 0);

  unfreeze(p, "hidden1");
  g.forward();
  g.backward(loss);
  adam.step();
  EXPECT_EQ(adam.state("hidden1.weight").step, 2);
  EXPECT_GT((p.hidden1.weight.value() - w_before).cwiseAbs().maxCoeff(), 0.0);
}

TEST(ZeroGrad, ClearsEveryGradient) {
  Policy p;
  for (auto& q : parameters<double>(p)) Eigen::Map<Eigen::ArrayXd>(q.slot->grad, q.size()).setConstant(2.0);
  zero_grad(p);
  for (auto& q : parameters<double>(p))
    EXPECT_EQ(Eigen::Map<Eigen::ArrayXd>(q.slot->grad, q.size()).abs().maxCoeff(), 0.0) << q.name;
}

TEST(Parameters, RowVectorFlagFollowsTheParamType) {
  Linear<double> lin(3, 1);
  auto ps = parameters<double>(lin);
  EXPECT_FALSE(ps[0].row_vector);  // weight 1 x 3 is still a matrix: torch holds it as [1, 3]
  EXPECT_TRUE(ps[1].row_vector);   // bias: torch holds it as [1]
}

}  // namespace
}  // namespace odm::nn
