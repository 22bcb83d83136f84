// The pretraining loss (include/odm/pretrain/pretrain_loss.hpp): a hand-made case in both layouts
// (which rows and cells count, written out by hand, and the value recomputed from the heads'
// outputs), NaN where nothing may count changes nothing, eta_p = 0 gives the state head a zero
// gradient, a gradient check in double of the whole loss, and refusals.
#include <cmath>
#include <limits>
#include <set>

#include "odm/pretrain/pretrain_loss.hpp"
#include "support/error_of.hpp"
#include "support/model_fixture.hpp"
#include "support/test_support.hpp"

namespace odm::pretrain {
namespace {
#define EXPECT_THROW_MESSAGE(statement, text) \
  EXPECT_NE(test::error_of([&] { (void)statement; }).find(text), std::string::npos) \
      << test::error_of([&] { (void)statement; })
using model::Layout;
using Mat = RowMatrix<double>;
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// The tiny body (K 3, n 3, m 2, x 2): joint 2 is padding, joint 1 lacks feature 2 and slot 1.
// Its action cells (k m + s) and state cells (k n + f, then K n + c) by hand:
const std::set<Index> kActionCells = {0, 1, 2};           // joint 0 slots 0, 1; joint 1 slot 0
const std::set<Index> kStateCells = {0, 1, 2, 3, 4, 9, 10};  // joint 0 all, joint 1 f 0-1, x 0-1

struct Case {
  env::Morphology body = test::tiny_body();
  model::OdmModel<double> model;
  test::BatchData<double> data;  // B 2, T 3; sample 0 padded at step 0
  Mat actions, observations, extero;
  explicit Case(Layout layout)
      : model(test::tiny_config(layout), {model::family_of(body, "tiny")}), data(body, 2, 3, 5) {
    std::mt19937_64 rng(3);
    model.reset(rng);
    actions = test::random_matrix(6, 6, 11);
    observations = test::random_matrix(6, 9, 12);
    extero = test::random_matrix(6, 2, 13);
    // NaN in everything that must not count: the padded step, masked cells.
    actions.row(0).setConstant(kNaN), observations.row(0).setConstant(kNaN), extero.row(0).setConstant(kNaN);
    for (Index r = 0; r < 6; ++r) {
      for (Index c = 0; c < 6; ++c)
        if (!kActionCells.count(c)) actions(r, c) = kNaN;
      for (Index c = 0; c < 9; ++c)
        if (!kStateCells.count(c)) observations(r, c) = kNaN;
    }
  }
  PretrainTargets<double> targets() const { return {actions, observations, extero, data.valid}; }
};

double state_target(const Case& c, Index row, Index cell) {
  return cell < 9 ? c.observations(row, cell) : c.extero(row, cell - 9);
}

void hand_made(Layout layout) {
  Case c(layout);
  ad::Graph<double> g;
  auto net = c.model.build(g, "tiny", c.body, 2, 3);
  PretrainLoss<double> loss(g, net, layout, {.imitation = 1.0, .prediction = 0.1});
  c.model.set_inputs(net, c.data.view());
  loss.set_targets(net, c.targets());
  g.forward();
  // Rows that count, by hand. Actions: every real step (sample 0's step 0 is padding).
  const std::set<Index> action_rows = {1, 2, 3, 4, 5};
  // States: interleaved row h predicts s_h and needs step h - 1 real: sample 0 step 2, sample 1
  // steps 1, 2. Step tokens: row h predicts s_{h+1} and needs h + 1 < T and step h real:
  // sample 0 step 1 (-> s_2), sample 1 steps 0, 1 (-> s_1, s_2).
  const bool il = layout == Layout::interleaved;
  const std::set<Index> state_rows = il ? std::set<Index>{2, 4, 5} : std::set<Index>{1, 3, 4};
  double sa = 0, ss = 0;
  Index na = 0, ns = 0;
  const Mat a_hat = net.action_mean.value(), s_hat = net.state_prediction.value();
  for (Index r = 0; r < 6; ++r) {
    for (Index cell = 0; cell < 6; ++cell) {
      const bool kept = action_rows.count(r) && kActionCells.count(cell);
      EXPECT_EQ(loss.kept_actions().values()(r, cell), kept) << "action row " << r << " cell " << cell;
      if (kept) sa += std::pow(a_hat(r, cell) - c.actions(r, cell), 2), ++na;
    }
    for (Index cell = 0; cell < 11; ++cell) {
      const bool kept = state_rows.count(r) && kStateCells.count(cell);
      EXPECT_EQ(loss.kept_states().values()(r, cell), kept) << "state row " << r << " cell " << cell;
      if (kept) ss += std::pow(s_hat(r, cell) - state_target(c, il ? r : r + 1, cell), 2), ++ns;
    }
  }
  EXPECT_EQ(na, 15);
  EXPECT_EQ(ns, 21);
  const double imitation = sa / double(na), prediction = ss / double(ns);
  EXPECT_NEAR(loss.imitation.value()(0, 0), imitation, 1e-12);
  EXPECT_NEAR(loss.prediction.value()(0, 0), prediction, 1e-12);
  EXPECT_NEAR(loss.total.value()(0, 0), imitation + 0.1 * prediction, 1e-12);
  EXPECT_TRUE(std::isfinite(loss.total.value()(0, 0)));  // the NaN never reached it
  g.backward(loss.total);
  for (auto& p : c.model.parameters_for("tiny"))
    if (p.touched()) {
      for (Index i = 0; i < p.size(); ++i) ASSERT_TRUE(std::isfinite(p.slot->grad[i])) << p.name;
    }
}

TEST(PretrainLoss, HandMadeCaseInterleaved) { hand_made(Layout::interleaved); }
TEST(PretrainLoss, HandMadeCaseStepTokens) { hand_made(Layout::step_tokens); }

TEST(PretrainLoss, NoPredictionGivesTheStateHeadZeroGradient) {
  Case c(Layout::interleaved);
  ad::Graph<double> g;
  auto net = c.model.build(g, "tiny", c.body, 2, 3);
  PretrainLoss<double> loss(g, net, Layout::interleaved, {.imitation = 1.0, .prediction = 0.0});
  c.model.set_inputs(net, c.data.view());
  loss.set_targets(net, c.targets());
  g.forward();
  EXPECT_EQ(loss.total.value()(0, 0), loss.imitation.value()(0, 0));
  EXPECT_GT(loss.prediction.value()(0, 0), 0);  // still measured, for validation
  g.backward(loss.total);
  for (auto& p : c.model.parameters_for("tiny")) {
    const bool state_only = p.name.rfind("bodies.tiny.proj_s.", 0) == 0 || p.name.rfind("refine_state.", 0) == 0;
    const double largest = Eigen::Map<const Eigen::ArrayXd>(p.slot->grad, p.size()).abs().maxCoeff();
    if (state_only) {
      EXPECT_EQ(largest, 0.0) << p.name;
    }
    if (p.name.rfind("bodies.tiny.proj_a.", 0) == 0) {
      EXPECT_GT(largest, 0.0) << p.name;
    }
  }
}

void gradient_check(Layout layout, bool prompt, bool refine) {
  Case c(layout);
  model::OdmModel<double> model(test::tiny_config(layout, prompt, refine), {model::family_of(c.body, "tiny")});
  std::mt19937_64 rng(9);
  model.reset(rng);
  // Parameters the loss reaches: not the value head or log-std (PPO's), not BOS in step tokens.
  std::vector<ad::Slot<double>*> reached;
  for (ad::Slot<double>* s : test::model_slots(model)) {
    const bool absent = s->name.rfind("bodies.tiny.proj_v.", 0) == 0 || s->name == "bodies.tiny.log_std" ||
                        (layout == Layout::step_tokens && s->name == "bos");
    if (!absent) reached.push_back(s);
  }
  const auto r = ad::check_gradients(
      [&](ad::Graph<double>& g, const std::vector<ad::Var<double>>&) {
        auto net = model.build(g, "tiny", c.body, 2, 3);
        auto loss = std::make_shared<PretrainLoss<double>>(g, net, layout, LossWeights{.imitation = 1.0, .prediction = 0.7});
        model.set_inputs(net, c.data.view());
        loss->set_targets(net, c.targets());
        return loss->total;
      },
      {}, reached);
  EXPECT_TRUE(r.ok) << r.message;
}

TEST(PretrainLoss, GradientCheckInterleaved) { gradient_check(Layout::interleaved, true, true); }
TEST(PretrainLoss, GradientCheckStepTokens) { gradient_check(Layout::step_tokens, false, false); }

TEST(PretrainLoss, Refusals) {
  Case c(Layout::interleaved);
  ad::Graph<double> g;
  auto last = c.model.build(g, "tiny", c.body, 2, 3, model::HeadRows::last_step);
  EXPECT_THROW_MESSAGE((PretrainLoss<double>(g, last, Layout::interleaved, {})), "heads on every step");
  auto net = c.model.build(g, "tiny", c.body, 2, 3);
  EXPECT_THROW_MESSAGE((PretrainLoss<double>(g, net, Layout::interleaved, {.imitation = -1})), "eta_i = -1");
  EXPECT_THROW_MESSAGE((PretrainLoss<double>(g, net, Layout::interleaved, {.imitation = 0, .prediction = 0})),
                       "not both 0");
  PretrainLoss<double> loss(g, net, Layout::interleaved, {});
  const Mat wrong = Mat::Zero(6, 5);
  EXPECT_THROW_MESSAGE(loss.set_targets(net, {wrong, c.observations, c.extero, c.data.valid}),
                       "actions is 6x5, body 'tiny' (B 2, T 3) needs 6x6");
}

}  // namespace
}  // namespace odm::pretrain
