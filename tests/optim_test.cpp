// AdamW and gradient clipping against torch.optim.AdamW / clip_grad_norm_ (tests/golden/adam.txt).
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
    m.w.grad() = ref["gw" + s];
    m.b.grad() = ref["gb" + s];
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
  m.w.grad().setOnes();
  m.b.grad().setOnes();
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
  m.w.grad().setOnes();
  m.b.grad()(0, 0) = std::nan("");
  const double n = clip_grad_norm(nn::parameters<double>(m), 1.0);
  EXPECT_TRUE(std::isnan(n));
  EXPECT_EQ(m.w.grad()(0, 0), 1.0);
}

}  // namespace
}  // namespace odm::optim
