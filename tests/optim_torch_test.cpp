// Adam, AdamW, clipping, schedules and a frozen parameter against torch.optim
// (tests/golden/optim.txt, made by tests/torch/make_optim_golden.py).
#define EIGEN_RUNTIME_NO_MALLOC  // StepDoesNotAllocate
#include <algorithm>

#include "odm/nn/parameters.hpp"
#include "odm/optim/adam.hpp"
#include "odm/optim/schedule.hpp"
#include "support/golden.hpp"
#include "support/test_support.hpp"

namespace odm::optim {
namespace {

struct Model {
  ad::Param<double> w{4, 3};
  ad::Param<double, 1, ad::Dynamic> b{1, 3};  // a 1-D tensor in torch
  template <class F>
  void visit(F&& f) {
    f("w", w);
    f("b", b);
  }
};

constexpr int kSteps = 8;
constexpr double kTol = 1e-12;

double max_diff(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b) {
  EXPECT_EQ(a.rows(), b.rows());
  EXPECT_EQ(a.cols(), b.cols());
  return (a - b).cwiseAbs().maxCoeff();
}

// Optimizer state is flat, in the parameter's row-major order.
template <class V>
Eigen::MatrixXd as_matrix(const V& flat, const Eigen::MatrixXd& like) {
  return Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(
      flat.data(), like.rows(), like.cols());
}

// Replays one scenario of the script: same start, same gradients, the same steps.
template <class Opt, class Lr>
void replay(const std::string& tag, Lr lr_of, double clip = 0, std::vector<int> frozen_b = {}) {
  const test::Golden ref("optim.txt");
  Model m;
  m.w.assign(ref["w0"]);
  m.b.assign(ref["b0"].transpose());
  auto params = nn::parameters<double>(m);
  Opt opt(params, {.lr = lr_of(0), .beta1 = tag == "adam" ? 0.8 : 0.9,
                   .beta2 = tag == "adam" ? 0.95 : 0.999, .eps = tag == "adam" ? 1e-6 : 1e-8,
                   .weight_decay = tag == "adam" ? 0.1 : 0.01});
  for (int t = 0; t < kSteps; ++t) {
    const std::string s = std::to_string(t), n = std::to_string(t + 1);
    const bool b_frozen = std::find(frozen_b.begin(), frozen_b.end(), t) != frozen_b.end();
    m.b.set_frozen(b_frozen);
    m.w.set_grad(ref["gw" + s]);
    m.b.set_grad(ref["gb" + s].transpose());
    if (clip > 0) {
      EXPECT_NEAR(clip_grad_norm(params, clip), ref[tag + ".norm" + s](0, 0), kTol);
    }
    opt.set_lr(lr_of(t));
    EXPECT_NEAR(opt.lr(), ref[tag + ".lr" + s](0, 0), kTol) << tag << " step " << t;
    opt.step();
    EXPECT_LT(max_diff(m.w.value(), ref[tag + ".w" + n]), kTol) << tag << " step " << t;
    EXPECT_LT(max_diff(m.b.value().transpose(), ref[tag + ".b" + n]), kTol) << tag << " step " << t;
  }
  for (const char* name : {"w", "b"}) {
    const std::string key = tag + "." + name;
    const auto& st = opt.state(name);
    EXPECT_EQ(double(st.step), ref[key + ".step"](0, 0)) << key;
    EXPECT_LT(max_diff(as_matrix(st.exp_avg, ref[key + ".exp_avg"]), ref[key + ".exp_avg"]), kTol) << key;
    EXPECT_LT(max_diff(as_matrix(st.exp_avg_sq, ref[key + ".exp_avg_sq"]), ref[key + ".exp_avg_sq"]), kTol) << key;
  }
  EXPECT_EQ(opt.steps(), kSteps);
}

TEST(TorchOptim, AdamWithCoupledL2MatchesTorchAdam) {
  replay<Adam<double>>("adam", ConstantLr{0.05});
}

TEST(TorchOptim, AdamWMatchesTorchAdamW) { replay<AdamW<double>>("adamw", ConstantLr{0.05}); }

TEST(TorchOptim, AdamWWithClippingMatches) {
  replay<AdamW<double>>("adamw_clip", ConstantLr{0.05}, 1.5);
}

TEST(TorchOptim, AdamWWithWarmupCosineScheduleMatches) {
  replay<AdamW<double>>("adamw_sched",
                        CosineWithWarmup{.peak = 0.05, .warmup = 3, .total = kSteps, .floor = 0.005,
                                         .start_factor = 0.25},
                        1.5);
}

// torch skips a parameter without a gradient: value, moments and its own step count stay put.
TEST(TorchOptim, FrozenParameterKeepsItsMomentsAndStepLikeTorch) {
  replay<AdamW<double>>("frozen", ConstantLr{0.05}, 0, {2, 3, 5});
}

TEST(TorchOptim, AdamAndAdamWDifferWithWeightDecay) {
  // guards the replay above against comparing a scenario with itself
  const test::Golden ref("optim.txt");
  EXPECT_GT(max_diff(ref["adam.w8"], ref["adamw.w8"]), 1e-3);
}

TEST(Schedules, LinearDecayMatchesTorchLinearLR) {
  const test::Golden ref("optim.txt");
  const LinearDecay s{.lr = 1e-3, .floor = 1e-4, .steps = 10};
  const Eigen::MatrixXd& want = ref["linear_decay"];
  for (Index t = 0; t < want.size(); ++t) EXPECT_NEAR(s(long(t)), want(t), 1e-15) << t;
}

TEST(Schedules, CosineWithWarmupMatchesTorchSequentialLR) {
  const test::Golden ref("optim.txt");
  const CosineWithWarmup s{.peak = 3e-4, .warmup = 5, .total = 20, .floor = 1e-5,
                           .start_factor = 0.1};
  const Eigen::MatrixXd& want = ref["cosine_warmup"];
  for (Index t = 0; t < want.size(); ++t) EXPECT_NEAR(s(long(t)), want(t), 1e-15) << t;
  EXPECT_EQ(s(1000), 1e-5);  // past the end it stays at the floor
}

TEST(Schedules, ConstantAndBadArguments) {
  EXPECT_EQ(ConstantLr{0.5}(12345), 0.5);
  EXPECT_THROW((void)(LinearDecay{1, 0, 0}(3)), ValueError);
  EXPECT_THROW((void)(CosineWithWarmup{.peak = 1, .warmup = 5, .total = 5}(1)), ValueError);
}

TEST(Optimizer, StateByNameAndErrors) {
  Model m;
  AdamW<double> opt(nn::parameters<double>(m), {});
  EXPECT_EQ(opt.index_of("b"), 1u);
  EXPECT_EQ(opt.state("w").exp_avg.size(), 12);
  try {
    (void)opt.state("bias");
    FAIL() << "no throw";
  } catch (const ValueError& e) {
    EXPECT_NE(std::string(e.what()).find("'bias'"), std::string::npos) << e.what();
  }
  EXPECT_THROW(opt.set_lr(-1), ValueError);
  auto twice = nn::parameters<double>(m);
  twice.push_back(twice[0]);
  EXPECT_THROW(AdamW<double>(twice, {}), ValueError);
  EXPECT_THROW((void)clip_grad_norm(nn::parameters<double>(m), -1.0), ValueError);
}

// After the first step (moments exist), a step allocates nothing.
TEST(Optimizer, StepDoesNotAllocate) {
  Model m;
  m.w.grad().setConstant(0.5);
  m.b.grad().setConstant(-0.5);
  auto params = nn::parameters<double>(m);
  Adam<double> adam(params, {.weight_decay = 0.1});
  AdamW<double> adamw(params, {.weight_decay = 0.1});
  auto touch = [&] { m.w.slot()->touched = m.b.slot()->touched = true; };
  Eigen::internal::set_is_malloc_allowed(false);
  touch();
  adam.step();
  touch();
  adamw.step();
  touch();
  (void)clip_grad_norm(params, 0.1);
  Eigen::internal::set_is_malloc_allowed(true);
  SUCCEED();
}

}  // namespace
}  // namespace odm::optim
