// Losses: masked MSE and the diagonal-Gaussian terms. Each is checked three ways: gradients by
// central differences, values by formulas written out here, and values and gradients against
// PyTorch (tests/golden/losses.txt, made by tests/torch/make_loss_golden.py).
#include <cmath>
#include <numbers>

#include "support/golden.hpp"
#include "support/test_support.hpp"

namespace odm::ad {
namespace {
using test::random_matrix;
using V = std::vector<Var<double>>;
constexpr double kTol = 1e-12;

Eigen::Array<bool, -1, -1> keep_of(const Eigen::MatrixXd& m) { return m.array() != 0.0; }

double max_diff(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b) {
  EXPECT_EQ(a.rows(), b.rows());
  EXPECT_EQ(a.cols(), b.cols());
  return a.size() == 0 ? 0.0 : (a - b).cwiseAbs().maxCoeff();
}

TEST(Mse, GradientsPlainAndMasked) {
  ODM_EXPECT_GRADIENTS([](Graph<double>& g, const V& v) { return g.let(mse(v[0], v[1])); },
                       (std::vector{param("pred", random_matrix(4, 3, 1)),
                                    input("target", random_matrix(4, 3, 2))}));
  GraphBuilder masked = [](Graph<double>& g, const V& v) {
    Mask m = g.mask(4, 3);
    m.assign(keep_of(random_matrix(4, 3, 3).array().max(0.0).matrix()));
    return g.let(masked_mse(tanh(v[0]), v[1], m));
  };
  ODM_EXPECT_GRADIENTS(masked, (std::vector{param("pred", random_matrix(4, 3, 4)),
                                            input("target", random_matrix(4, 3, 5))}));
}

TEST(Mse, ByHandAndNothingKept) {
  Graph<double> g;
  auto p = g.input(2, 2, GradMode::accumulate), t = g.input(2, 2);
  p.assign((Eigen::Matrix2d() << 1, 2, 3, 4).finished());
  t.assign((Eigen::Matrix2d() << 0, 2, 5, std::nan("")).finished());  // NaN sits under the mask
  Mask m = g.mask(2, 2);
  m.assign((Eigen::Array<bool, 2, 2>() << true, true, true, false).finished());
  auto loss = g.let(masked_mse(p, t, m));
  g.forward();
  EXPECT_DOUBLE_EQ(loss.value()(0, 0), (1.0 + 0.0 + 4.0) / 3.0);
  g.backward(loss);
  EXPECT_EQ(p.grad(), (Eigen::Matrix2d() << 2.0 / 3, 0, -4.0 / 3, 0).finished());
  m.assign(Eigen::Array<bool, 2, 2>::Constant(false));
  p.zero_grad();
  g.forward();
  g.backward(loss);
  EXPECT_EQ(loss.value()(0, 0), 0.0);
  EXPECT_EQ(p.grad(), Eigen::Matrix2d::Zero());
}

TEST(Mse, AgreesWithPyTorch) {
  const test::Golden ref("losses.txt");
  for (bool masked : {true, false}) {
    Graph<double> g;
    auto p = g.input(5, 4, GradMode::accumulate), t = g.input(5, 4, GradMode::accumulate);
    p.assign(ref["pred"]);
    t.assign(ref["target"]);
    Mask m = g.mask(5, 4);
    m.assign(keep_of(ref["mask"]));
    auto loss = masked ? g.let(masked_mse(p, t, m)) : g.let(mse(p, t));
    g.forward();
    g.backward(loss);
    const std::string k = masked ? "mse" : "mse_plain";
    EXPECT_LT(max_diff(loss.value(), ref[k]), kTol);
    EXPECT_LT(max_diff(p.grad(), ref[k + ".dpred"]), kTol);
    EXPECT_LT(max_diff(t.grad(), ref[k + ".dtarget"]), kTol);
  }
}

TEST(GaussianLogProb, GradientsSharedAndPerSampleLogStd) {
  for (Index ls_rows : {1, 6}) {
    GraphBuilder build = [](Graph<double>& g, const V& v) {
      return g.let(gaussian_log_prob(v[0], v[1], v[2]));
    };
    ODM_EXPECT_GRADIENTS(build, (std::vector{param("mu", random_matrix(6, 3, 6)),
                                             param("log_std", random_matrix(ls_rows, 3, 7, -0.5, 0.5)),
                                             input("x", random_matrix(6, 3, 8))}));
  }
  GraphBuilder masked = [](Graph<double>& g, const V& v) {
    Mask m = g.mask(2, 3);  // rows repeat: samples alternate between two bodies
    m.assign((Eigen::Array<bool, 2, 3>() << true, true, false, true, false, false).finished());
    return g.let(gaussian_log_prob(v[0], v[1], v[2], m));
  };
  ODM_EXPECT_GRADIENTS(masked, (std::vector{param("mu", random_matrix(6, 3, 9)),
                                            param("log_std", random_matrix(1, 3, 10)),
                                            input("x", random_matrix(6, 3, 11))}));
}

TEST(GaussianLogProb, ByHand) {
  Graph<double> g;
  auto mu = g.input(1, 2), ls = g.input(1, 2), x = g.input(1, 2);
  mu.assign(Eigen::RowVector2d(0.5, -1.0));
  ls.assign(Eigen::RowVector2d(std::log(2.0), 0.0));
  x.assign(Eigen::RowVector2d(1.5, 0.0));
  auto lp = g.let(gaussian_log_prob(mu, ls, x));
  g.forward();
  // N(1.5; 0.5, 2) + N(0; -1, 1)
  const double want = -0.5 * 0.25 - std::log(2.0) - 0.5 * std::log(2 * std::numbers::pi) +
                      -0.5 * 1.0 - 0.5 * std::log(2 * std::numbers::pi);
  EXPECT_NEAR(lp.value()(0, 0), want, kTol);
}

TEST(GaussianLogProb, AgreesWithPyTorch) {
  const test::Golden ref("losses.txt");
  Graph<double> g;
  auto mu = g.input(5, 4, GradMode::accumulate), x = g.input(5, 4, GradMode::accumulate);
  Param<double> ls(1, 4);
  mu.assign(ref["mu"]);
  x.assign(ref["x"]);
  ls.assign(ref["log_std"]);
  Mask m = g.mask(5, 4);
  m.assign(keep_of(ref["mask"]));
  auto lp = g.let(gaussian_log_prob(mu, ls, x, m));
  g.forward();
  g.backward(lp, ref["w"]);
  EXPECT_LT(max_diff(lp.value(), ref["logp"]), kTol);
  EXPECT_LT(max_diff(mu.grad(), ref["logp.dmu"]), kTol);
  EXPECT_LT(max_diff(ls.grad(), ref["logp.dlog_std"]), kTol);
  EXPECT_LT(max_diff(x.grad(), ref["logp.dx"]), kTol);
  EXPECT_EQ(lp.value()(2, 0), 0.0);  // every dimension of sample 2 masked
}

TEST(GaussianEntropy, GradientsValuesAndPyTorch) {
  ODM_EXPECT_GRADIENTS([](Graph<double>& g, const V& v) { return g.let(gaussian_entropy(v[0])); },
                       std::vector{param("log_std", random_matrix(3, 4, 12))});
  GraphBuilder masked = [](Graph<double>& g, const V& v) {
    Mask m = g.mask(5, 4);
    m.assign(keep_of(random_matrix(5, 4, 13).array().max(0.0).matrix()));
    return g.let(gaussian_entropy(v[0], m));
  };
  ODM_EXPECT_GRADIENTS(masked, std::vector{param("log_std", random_matrix(1, 4, 14))});

  const test::Golden ref("losses.txt");
  Graph<double> g;
  Param<double> ls(1, 4);
  ls.assign(ref["log_std"]);
  Mask m = g.mask(5, 4);
  m.assign(keep_of(ref["mask"]));
  auto h = g.let(gaussian_entropy(ls, m));
  g.forward();
  g.backward(h, ref["w"]);
  EXPECT_LT(max_diff(h.value(), ref["entropy"]), kTol);
  EXPECT_LT(max_diff(ls.grad(), ref["entropy.dlog_std"]), kTol);
  // By hand: each kept dimension contributes log_std + (1 + log 2 pi) / 2.
  const double c = 0.5 * (1 + std::log(2 * std::numbers::pi));
  for (Index i = 0; i < 5; ++i) {
    double want = 0;
    for (Index j = 0; j < 4; ++j)
      if (ref["mask"](i, j) != 0) want += ref["log_std"](0, j) + c;
    EXPECT_NEAR(h.value()(i, 0), want, kTol);
  }
}

TEST(GaussianKl, GradientsValuesAndPyTorch) {
  GraphBuilder build = [](Graph<double>& g, const V& v) {
    return g.let(gaussian_kl(v[0], v[1], v[2], v[3]));
  };
  ODM_EXPECT_GRADIENTS(build, (std::vector{param("mu1", random_matrix(4, 3, 15)),
                                           param("ls1", random_matrix(4, 3, 16, -0.5, 0.5)),
                                           input("mu2", random_matrix(4, 3, 17)),
                                           param("ls2", random_matrix(1, 3, 18, -0.5, 0.5))}));
  const test::Golden ref("losses.txt");
  Graph<double> g;
  auto mu1 = g.input(5, 4, GradMode::accumulate), ls1 = g.input(5, 4, GradMode::accumulate);
  auto mu2 = g.input(5, 4, GradMode::accumulate), ls2 = g.input(5, 4, GradMode::accumulate);
  mu1.assign(ref["mu1"]);
  ls1.assign(ref["ls1"]);
  mu2.assign(ref["mu2"]);
  ls2.assign(ref["ls2"]);
  Mask m = g.mask(5, 4);
  m.assign(keep_of(ref["mask"]));
  auto kl = g.let(gaussian_kl(mu1, ls1, mu2, ls2, m));
  g.forward();
  g.backward(kl, ref["w"]);
  EXPECT_LT(max_diff(kl.value(), ref["kl"]), kTol);
  EXPECT_LT(max_diff(mu1.grad(), ref["kl.dmu1"]), kTol);
  EXPECT_LT(max_diff(ls1.grad(), ref["kl.dls1"]), kTol);
  EXPECT_LT(max_diff(mu2.grad(), ref["kl.dmu2"]), kTol);
  EXPECT_LT(max_diff(ls2.grad(), ref["kl.dls2"]), kTol);
  // KL of a distribution with itself is zero.
  mu2.assign(ref["mu1"]);
  ls2.assign(ref["ls1"]);
  g.forward();
  EXPECT_LT(kl.value().cwiseAbs().maxCoeff(), kTol);
}

TEST(Gaussian, ShapeErrors) {
  Graph<double> g;
  auto mu = g.input(4, 3), x = g.input(4, 3), ls_bad = g.input(2, 3), ls = g.input(1, 3);
  EXPECT_THROW((void)gaussian_log_prob(mu, ls_bad, x), ShapeError);
  EXPECT_THROW((void)gaussian_log_prob(mu, ls, g.input(4, 2)), ShapeError);
  EXPECT_THROW((void)gaussian_log_prob(mu, ls, x, g.mask(3, 3)), ShapeError);
  EXPECT_THROW((void)gaussian_kl(mu, ls, g.input(3, 3), ls), ShapeError);
  EXPECT_THROW((void)gaussian_entropy(ls_bad, g.mask(4, 3)), ShapeError);
}

}  // namespace
}  // namespace odm::ad
