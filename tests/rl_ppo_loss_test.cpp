// The PPO loss: values and gradients against PyTorch (tests/golden/ppo_loss.txt, made by
// tests/torch/make_ppo_loss_golden.py), a central-difference gradient check in double for both
// settings and both log-std layouts, a hand-worked clipping case, and bad options.
#include <cmath>

#include "odm/rl/mlp_actor_critic.hpp"
#include "odm/rl/observation_window.hpp"
#include "odm/rl/ppo_loss.hpp"
#include "support/rl_bodies.hpp"
#include "support/golden.hpp"
#include "support/test_support.hpp"

namespace odm::rl {
namespace {

using ad::Graph;
using ad::Var;
using V = std::vector<Var<double>>;

PpoLossOptions sb3_options() {
  return {.clip = 0.2, .clip_value = 0.0, .kl_coef = 0.0, .actor_coef = -1.0, .critic_coef = 0.5,
          .entropy_coef = 0.01};
}
PpoLossOptions paper_options() {
  return {.clip = 0.1, .clip_value = 0.2, .kl_coef = 0.1, .actor_coef = -1.0, .critic_coef = 0.1,
          .entropy_coef = 0.0};
}

void fill(const PpoLoss<double>& l, const test::Golden& ref) {
  l.actions.assign(ref["actions"]);
  l.old_log_probs.assign(ref["old_log_prob"]);
  l.advantages.assign(ref["advantages"]);
  l.returns.assign(ref["returns"]);
  l.old_values.assign(ref["old_values"]);
  l.old_means.assign(ref["old_mean"]);
  l.old_log_stds.assign(ref["old_log_std"]);
}

double max_diff(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b) {
  EXPECT_EQ(a.rows(), b.rows());
  EXPECT_EQ(a.cols(), b.cols());
  return (a - b).cwiseAbs().maxCoeff();
}

TEST(PpoLoss, AgreesWithPyTorch) {
  const test::Golden ref("ppo_loss.txt");
  for (const auto& [key, options] : {std::pair{"sb3", sb3_options()}, {"paper", paper_options()}}) {
    const std::string k = std::string(key) + ".";
    ad::Param<double> mean(7, 3), log_std(1, 3), value(7, 1);
    mean.assign(ref["mean"]), log_std.assign(ref["log_std"]), value.assign(ref["value"]);
    Graph<double> g;
    const auto loss = build_ppo_loss<double>(g, {mean.var(), log_std.var(), value.var()}, options);
    fill(loss, ref);
    g.forward();
    g.backward(loss.total);
    EXPECT_LT(max_diff(loss.total.value(), ref[k + "total"]), 1e-12) << key;
    EXPECT_LT(max_diff(loss.surrogate.value(), ref[k + "surrogate"]), 1e-12) << key;
    EXPECT_LT(max_diff(loss.value_loss.value(), ref[k + "value_loss"]), 1e-12) << key;
    EXPECT_LT(max_diff(loss.entropy.value(), ref[k + "entropy"]), 1e-12) << key;
    if (options.kl_coef != 0) {
      EXPECT_LT(max_diff(loss.kl.value(), ref[k + "kl"]), 1e-12) << key;
    }
    EXPECT_NEAR(loss.clip_fraction(options.clip), ref[k + "clip_fraction"](0, 0), 1e-15) << key;
    EXPECT_NEAR(loss.approx_kl(), ref[k + "approx_kl"](0, 0), 1e-12) << key;
    EXPECT_LT(max_diff(mean.grad(), ref[k + "dmean"]), 1e-12) << key;
    EXPECT_LT(max_diff(log_std.grad(), ref[k + "dlog_std"]), 1e-12) << key;
    EXPECT_LT(max_diff(value.grad(), ref[k + "dvalue"]), 1e-12) << key;
    // The reference data exercises both sides of the clip range.
    EXPECT_GT(loss.clip_fraction(options.clip), 0.2) << key;
    EXPECT_LT(loss.clip_fraction(options.clip), 1.0) << key;
  }
  // ... and both sides of the value clip range (0.2) in the paper setting.
  const Index clipped = ((ref["value"] - ref["old_values"]).array().abs() > 0.2).count();
  EXPECT_GT(clipped, 0);
  EXPECT_LT(clipped, 7);
}

TEST(PpoLoss, GradientsInDoubleBothSettingsBothLogStdLayouts) {
  const test::Golden ref("ppo_loss.txt");
  for (const PpoLossOptions& options : {sb3_options(), paper_options()})
    for (Index ls_rows : {1, 7}) {
      ad::GraphBuilder build = [&](Graph<double>& g, const V& v) -> Var<double> {
        const auto loss = build_ppo_loss<double>(g, {v[0], v[1], v[2]}, options);
        fill(loss, ref);
        return loss.total;
      };
      Eigen::MatrixXd ls = ref["log_std"].replicate(ls_rows, 1);
      if (ls_rows > 1) ls += 0.05 * test::random_matrix(ls_rows, 3, 4);
      ODM_EXPECT_GRADIENTS(build, (std::vector{ad::param("mean", ref["mean"]),
                                               ad::param("log_std", ls),
                                               ad::param("value", ref["value"])}));
    }
}

TEST(PpoLoss, GradientsThroughTheMlpPolicyInDouble) {
  // The whole chain PPO needs: observations -> SB3 MLP -> loss, w.r.t. every policy parameter.
  const test::Golden ref("ppo_loss.txt");
  MlpActorCritic<double> policy(test::flat_morphology("b", 4, 3), {6, 5});
  std::mt19937_64 init(2);
  policy.reset(init);
  for (const auto& np : policy.parameters())  // away from the tiny 0.01 head, log_std nonzero
    for (Index k = 0; k < np.size(); ++k) np.slot->value[k] = 0.7 * std::sin(1.3 * double(k) + double(np.size()));
  std::vector<ad::Slot<double>*> slots;
  for (const auto& np : policy.parameters()) slots.push_back(np.slot);
  const Eigen::MatrixXd obs = test::random_matrix(7, 4, 21);
  for (const PpoLossOptions& options : {sb3_options(), paper_options()}) {
    ad::GraphBuilder build = [&](Graph<double>& g, const V&) -> Var<double> {
      auto net = policy.build(g, 7);
      policy.set_observations(net, ObservationWindow<double>::single_step(policy.morphology(), obs).view());
      const auto loss = build_ppo_loss<double>(g, net.heads, options);
      fill(loss, ref);
      return loss.total;
    };
    const auto report = ad::check_gradients(build, {}, slots);
    EXPECT_TRUE(report.ok) << report.message;
  }
}

TEST(PpoLoss, ClippingByHand) {
  // Two samples, one action dimension, log-std 0 (std 1), old log-probs chosen so the ratios are
  // e^0.5 (above 1 + eps) and e^-0.5 (below 1 - eps), advantages +1 and +1.
  ad::Param<double> mean(2, 1), log_std(1, 1), value(2, 1);
  Graph<double> g;
  const PpoLossOptions o{.clip = 0.2, .critic_coef = 0.0};
  const auto l = build_ppo_loss<double>(g, {mean.var(), log_std.var(), value.var()}, o);
  const double lp0 = -0.5 * std::log(2 * std::numbers::pi);  // log N(0; 0, 1)
  l.actions.assign(Eigen::Vector2d(0, 0));
  l.old_log_probs.assign(Eigen::Vector2d(lp0 - 0.5, lp0 + 0.5));
  l.advantages.assign(Eigen::Vector2d(1, 1));
  l.returns.assign(Eigen::Vector2d(0, 0));
  g.forward();
  g.backward(l.total);
  // min(r A, clip(r) A): sample 0 is clipped to 1.2 (no gradient), sample 1 keeps r = e^-0.5.
  EXPECT_NEAR(l.surrogate.value()(0, 0), 0.5 * (1.2 + std::exp(-0.5)), 1e-15);
  EXPECT_DOUBLE_EQ(l.clip_fraction(0.2), 1.0);
  // d log N(a; mu, 1)/d mu = a - mu = 0 at the mean: the mean gets no gradient here.
  EXPECT_EQ(mean.grad()(0, 0), 0.0);
  // d total / d log_std = -(1/2) * r_1 * d logp_1/ds = -(1/2) e^-0.5 (z^2 - 1) = e^-0.5 / 2.
  EXPECT_NEAR(log_std.grad()(0, 0), 0.5 * std::exp(-0.5), 1e-15);
}

TEST(PpoLoss, RejectsBadOptionsAndShapes) {
  ad::Param<double> mean(2, 1), log_std(1, 1), value(2, 1), wrong(3, 1);
  Graph<double> g;
  EXPECT_THROW(build_ppo_loss<double>(g, {mean.var(), log_std.var(), value.var()}, {.clip = 0}),
               ValueError);
  EXPECT_THROW(build_ppo_loss<double>(g, {mean.var(), log_std.var(), value.var()},
                                      {.clip_value = -1}),
               ValueError);
  EXPECT_THROW(build_ppo_loss<double>(g, {mean.var(), log_std.var(), value.var()},
                                      {.kl_coef = std::nan("")}),
               ValueError);
  EXPECT_THROW(build_ppo_loss<double>(g, {mean.var(), log_std.var(), wrong.var()}, {}),
               ShapeError);
}

}  // namespace
}  // namespace odm::rl
