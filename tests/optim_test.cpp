// AdamW and gradient clipping against torch.optim.AdamW / clip_grad_norm_ (tests/golden/adam.txt),
// and the rule that a parameter no graph touched in a step does not move (docs/design/0040).
#include <random>

#include "odm/ad/graph.hpp"
#include "odm/ad/ops/mse.hpp"
#include "odm/ad/ops/transcendental.hpp"
#include "odm/nn/linear.hpp"
#include "odm/optim/adam.hpp"
#include "support/golden.hpp"
#include "support/test_support.hpp"

namespace odm::optim {
namespace {

struct Model {
  ad::Param<double> w{3, 2}, b{1, 2};
  template <class F>
  void visit(F&& f) {
    f("w", w);
    f("b", b);
  }
};

TEST(Adam, MatchesPyTorchAdamWWithClipping) {
  const test::Golden ref("adam.txt");
  Model m;
  m.w.assign(ref["w0"]);
  m.b.assign(ref["b0"]);
  auto params = nn::parameters<double>(m);
  AdamW<double> adam(params, {.lr = 0.05, .beta1 = 0.8, .beta2 = 0.95, .eps = 1e-6, .weight_decay = 0.1});
  for (int t = 0; t < 6; ++t) {
    const std::string s = std::to_string(t);
    m.w.set_grad(ref["gw" + s]);
    m.b.set_grad(ref["gb" + s]);
    EXPECT_NEAR(clip_grad_norm(params, 2.0), ref["norm" + s](0, 0), 1e-12);
    adam.step();
    EXPECT_LT((m.w.value() - ref["w" + std::to_string(t + 1)]).cwiseAbs().maxCoeff(), 1e-12) << t;
    EXPECT_LT((m.b.value() - ref["b" + std::to_string(t + 1)]).cwiseAbs().maxCoeff(), 1e-12) << t;
  }
}

TEST(Adam, FrozenParametersStayPut) {
  Model m;
  m.w.value().setOnes();
  m.b.value().setOnes();
  m.w.set_grad(Eigen::MatrixXd::Ones(3, 2));
  m.b.set_grad(Eigen::MatrixXd::Ones(1, 2));
  m.b.set_frozen(true);
  Adam<double> adam(nn::parameters<double>(m), {.lr = 0.1});
  adam.step();
  EXPECT_TRUE((m.w.value().array() < 1).all());
  EXPECT_EQ(m.b.value(), Eigen::RowVector2d::Ones());
}

TEST(Adam, RejectsBadOptions) {
  Model m;
  EXPECT_THROW(Adam<double>(nn::parameters<double>(m), {.lr = -1}), ValueError);
  EXPECT_THROW(Adam<double>(nn::parameters<double>(m), {.beta1 = 1.0}), ValueError);
  EXPECT_THROW(Adam<double>(nn::parameters<double>(m), {.eps = 0}), ValueError);
}

TEST(ClipGradNorm, NonFiniteNormIsReportedNotHidden) {
  Model m;
  m.w.set_grad(Eigen::MatrixXd::Ones(3, 2));
  m.b.set_grad(Eigen::MatrixXd::Constant(1, 2, std::nan("")));
  const double n = clip_grad_norm(nn::parameters<double>(m), 1.0);
  EXPECT_TRUE(std::isnan(n));
  EXPECT_EQ(m.w.grad()(0, 0), 1.0);
}

// One model, two bodies: a shared trunk and one head per body. A step's graph uses the trunk and
// the active body's head only; the other head must not move, by momentum or by weight decay,
// and must keep its moments and step count, so its next step is its second, not its third.
struct TwoBodies {
  nn::Linear<double> trunk{4, 3}, head_a{3, 2}, head_b{3, 2};
  template <class F>
  void visit(F&& f) {
    f("trunk", trunk), f("head_a", head_a), f("head_b", head_b);
  }
};

struct BodyGraph {
  ad::Graph<double> g;
  ad::Var<double> loss;
  BodyGraph(const TwoBodies& m, const nn::Linear<double>& head, unsigned seed) {
    auto x = g.input(5, 4);
    auto y = g.input(5, 2);
    x.assign(test::random_matrix(5, 4, seed));
    y.assign(test::random_matrix(5, 2, seed + 1));
    auto h = g.let(ad::tanh(m.trunk(x)));
    loss = g.let(ad::mse(head(h), y));
  }
  void step() {
    g.forward();
    g.backward(loss);
  }
};

// Adam's update of one parameter by hand (torch's formulas, adam.hpp), from its state before.
template <WeightDecay Decay>
Eigen::ArrayXd by_hand(Eigen::ArrayXd w, const Eigen::ArrayXd& g, AdamParamState<double> st,
                       const AdamOptions& o) {
  const long t = st.step + 1;
  Eigen::ArrayXd grad = g;
  if (Decay == WeightDecay::decoupled)
    w *= 1 - o.lr * o.weight_decay;
  else
    grad += o.weight_decay * w;
  const Eigen::ArrayXd m = o.beta1 * st.exp_avg + (1 - o.beta1) * grad;
  const Eigen::ArrayXd v = o.beta2 * st.exp_avg_sq + (1 - o.beta2) * grad.square();
  const double c1 = 1 - std::pow(o.beta1, double(t)), c2 = 1 - std::pow(o.beta2, double(t));
  return w - (o.lr / c1) * m / (v.sqrt() / std::sqrt(c2) + o.eps);
}

template <class P>
Eigen::ArrayXd flat(const P& p) {
  return Eigen::Map<const Eigen::ArrayXd>(p.slot()->value, p.size());
}
template <class P>
Eigen::ArrayXd flat_grad(const P& p) {
  return Eigen::Map<const Eigen::ArrayXd>(p.slot()->grad, p.size());
}

template <WeightDecay Decay>
void untouched_parameters_stay_put() {
  TwoBodies m;
  std::mt19937_64 rng(3);
  m.trunk.reset(rng), m.head_a.reset(rng), m.head_b.reset(rng);
  const AdamOptions o{.lr = 0.05, .beta1 = 0.8, .beta2 = 0.95, .eps = 1e-6, .weight_decay = 0.1};
  auto params = nn::parameters<double>(m);
  AdamBase<double, Decay> adam(params, o);
  BodyGraph a(m, m.head_a, 10), b(m, m.head_b, 20);
  const Eigen::ArrayXd b0 = flat(m.head_b.weight);

  a.step();
  adam.step();  // trunk and head_a move; head_b was in no graph
  EXPECT_TRUE((flat(m.head_b.weight) == b0).all());
  EXPECT_EQ(adam.state("head_b.weight").step, 0);
  EXPECT_EQ(adam.state("head_a.weight").step, 1);

  const Eigen::ArrayXd a1 = flat(m.head_a.weight), a1_bias = flat(m.head_a.bias);
  const AdamParamState<double> sa1 = adam.state("head_a.weight");
  ASSERT_GT(sa1.exp_avg.abs().maxCoeff(), 0.0);  // momentum that would move it if applied
  const Eigen::ArrayXd trunk1 = flat(m.trunk.weight);
  b.step();
  // head_a's gradient is stale (from body a's step): clipping must not count it.
  double sq = 0;
  for (const auto& p : params)
    if (p.name.rfind("head_a", 0) != 0)
      sq += Eigen::Map<const Eigen::ArrayXd>(p.slot->grad, p.size()).square().sum();
  EXPECT_NEAR(clip_grad_norm(params, 1e9), std::sqrt(sq), 1e-14);
  adam.step();  // trunk and head_b move; head_a must not
  EXPECT_TRUE((flat(m.head_a.weight) == a1).all()) << "moved by momentum or weight decay";
  EXPECT_TRUE((flat(m.head_a.bias) == a1_bias).all());
  const AdamParamState<double>& sa2 = adam.state("head_a.weight");
  EXPECT_EQ(sa2.step, 1);
  EXPECT_TRUE((sa2.exp_avg == sa1.exp_avg).all() && (sa2.exp_avg_sq == sa1.exp_avg_sq).all());
  EXPECT_EQ(adam.state("head_b.weight").step, 1);
  EXPECT_FALSE((flat(m.head_b.weight) == b0).all());
  EXPECT_FALSE((flat(m.trunk.weight) == trunk1).all());
  EXPECT_EQ(adam.state("trunk.weight").step, 2);

  // Body a again: head_a takes its second step from the state its first one left.
  a.step();
  const Eigen::ArrayXd expected = by_hand<Decay>(a1, flat_grad(m.head_a.weight), sa1, o);
  adam.step();
  EXPECT_LT((flat(m.head_a.weight) - expected).abs().maxCoeff(), 1e-15);
  EXPECT_EQ(adam.state("head_a.weight").step, 2);

  // No graph at all since the last step: nothing moves.
  const Eigen::ArrayXd t3 = flat(m.trunk.weight);
  adam.step();
  EXPECT_TRUE((flat(m.trunk.weight) == t3).all());
  EXPECT_EQ(adam.state("trunk.weight").step, 3);
}

TEST(Adam, AParameterNoGraphTouchedDoesNotMove) {
  untouched_parameters_stay_put<WeightDecay::coupled_l2>();
}
TEST(AdamW, AParameterNoGraphTouchedDoesNotMove) {
  untouched_parameters_stay_put<WeightDecay::decoupled>();
}

}  // namespace
}  // namespace odm::optim
