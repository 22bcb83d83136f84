// One ODM model for many bodies: hopper, humanoid and Unimal bodies in one model; training one
// body leaves every other body's tensors and Adam state bit-equal; Unimal bodies share
// bodies.unimal.* and an unseen one runs with no new parameters; a batch overfits; a steady-state
// training step allocates nothing; the presets' parameter counts (docs/model.md).
#include "support/allocation_counter.hpp"

#include "odm/ad/ops/mse.hpp"
#include "odm/ad/ops/elementwise.hpp"
#include "odm/optim/adam.hpp"
#include "support/model_fixture.hpp"
#include "support/test_support.hpp"

namespace odm::model {
namespace {
using S = float;

ModelConfig small_config() {
  ModelConfig c = test::tiny_config();
  c.width = 16;
  c.encoder_ffn = 32;
  c.time_ffn = 32;
  c.timestep_buckets = 16;
  return c;
}

// A pretraining-style loss for one body: MSE of the action grid and of the predicted state on
// their present cells (the targets: the batch's own next actions and states, shifted).
struct TrainGraph {
  ad::Graph<S> g;
  OdmNetwork<S> net;
  ad::Var<S> loss;
  TrainGraph(OdmModel<S>& model, const std::string& family, const env::Morphology& body, Index B,
             Index T, unsigned seed) {
    net = model.build(g, family, body, B, T);
    const test::BatchData<S> d(body, B, T, seed);
    model.set_inputs(net, d.view());
    auto action_target = g.input(net.action_mean.rows(), net.action_mean.cols());
    auto state_target = g.input(net.state_prediction.rows(), net.state_prediction.cols());
    action_target.assign(test::random_matrix(action_target.rows(), action_target.cols(), seed + 1)
                             .cwiseProduct(net_mask(net.action_mean.cols(), body, true, B * T)));
    state_target.assign(test::random_matrix(state_target.rows(), state_target.cols(), seed + 2)
                            .cwiseProduct(net_mask(net.state_prediction.cols(), body, false, B * T)));
    // Kept: present cells of valid steps; a state prediction also needs the previous step (row h
    // of the interleaved layout predicts s_h from the history through a_{h-1}).
    ad::Mask keep_a = g.mask(action_target.rows(), action_target.cols());
    ad::Mask keep_s = g.mask(state_target.rows(), state_target.cols());
    const Eigen::MatrixXd ma = net_mask(action_target.cols(), body, true, B * T);
    const Eigen::MatrixXd ms = net_mask(state_target.cols(), body, false, B * T);
    RowMatrix<bool> ka(ma.rows(), ma.cols()), ks(ms.rows(), ms.cols());
    for (Index b = 0; b < B; ++b)
      for (Index h = 0; h < T; ++h) {
        const Index r = b * T + h;
        const bool valid = d.valid(b, h), prev = h > 0 && d.valid(b, h - 1);
        for (Index c = 0; c < ka.cols(); ++c) ka(r, c) = valid && ma(r, c) != 0;
        for (Index c = 0; c < ks.cols(); ++c) ks(r, c) = prev && ms(r, c) != 0;
      }
    keep_a.assign(ka), keep_s.assign(ks);
    loss = g.let(ad::masked_mse(net.action_mean, action_target, keep_a) +
                 ad::masked_mse(net.state_prediction, state_target, keep_s) * S(0.1));
  }
  static Eigen::MatrixXd net_mask(Index cols, const env::Morphology& m, bool actions, Index rows) {
    Eigen::MatrixXd keep = Eigen::MatrixXd::Ones(rows, cols);
    const Index w = actions ? m.act_per_joint : m.obs_per_joint;
    for (Index k = 0; k < m.joints; ++k)
      for (Index c = 0; c < w; ++c)
        if (!(actions ? m.act_mask(k, c) : m.obs_mask(k, c))) keep.col(k * w + c).setZero();
    return keep;
  }
  void step(optim::AdamW<S>& adam) {
    g.forward();
    g.backward(loss);
    adam.step();
  }
};

struct Snapshot {
  std::vector<RowMatrix<S>> values;
  std::vector<optim::AdamParamState<S>> states;
};
Snapshot snapshot(OdmModel<S>& model, const optim::AdamW<S>& adam, const std::string& prefix) {
  Snapshot s;
  for (auto& p : nn::parameters<S>(model))
    if (nn::under_prefix(prefix, p.name)) {
      s.values.emplace_back(Eigen::Map<const RowMatrix<S>>(p.slot->value, p.slot->rows, p.slot->cols));
      s.states.push_back(adam.state(p.name));
    }
  return s;
}
bool bit_equal(const Snapshot& a, const Snapshot& b) {
  if (a.values.size() != b.values.size()) return false;
  for (std::size_t i = 0; i < a.values.size(); ++i) {
    if (!(a.values[i] == b.values[i])) return false;
    if (a.states[i].step != b.states[i].step || !(a.states[i].exp_avg == b.states[i].exp_avg).all() ||
        !(a.states[i].exp_avg_sq == b.states[i].exp_avg_sq).all())
      return false;
  }
  return true;
}

TEST(ModelBodies, TrainingOneBodyLeavesTheOthersBitEqual) {
  const env::Morphology hopper = test::hopper_like(), humanoid = test::humanoid_like();
  const env::Morphology uni_a = test::unimal_like("unimal-a", 5), uni_b = test::unimal_like("unimal-b", 9, 1);
  OdmModel<S> model(small_config(), {family_of(hopper, "hopper"), family_of(humanoid, "humanoid"),
                                     family_of(uni_a, "unimal")});
  std::mt19937_64 rng(1);
  model.reset(rng);
  optim::AdamW<S> adam(nn::parameters<S>(model), {.lr = 1e-3, .weight_decay = 0.01});
  TrainGraph hop(model, "hopper", hopper, 2, 3, 10), hum(model, "humanoid", humanoid, 2, 3, 20),
      ua(model, "unimal", uni_a, 2, 3, 30), ub(model, "unimal", uni_b, 2, 3, 40);
  for (int i = 0; i < 2; ++i) hum.step(adam), ua.step(adam);  // give them moments of their own

  const Snapshot humanoid_before = snapshot(model, adam, "bodies.humanoid");
  const Snapshot unimal_before = snapshot(model, adam, "bodies.unimal");
  const Snapshot backbone_before = snapshot(model, adam, "time_model");
  for (int i = 0; i < 3; ++i) hop.step(adam);
  EXPECT_TRUE(bit_equal(humanoid_before, snapshot(model, adam, "bodies.humanoid")));
  EXPECT_TRUE(bit_equal(unimal_before, snapshot(model, adam, "bodies.unimal")));
  EXPECT_FALSE(bit_equal(backbone_before, snapshot(model, adam, "time_model")));  // shared: it moves

  // A second Unimal body trains the same bodies.unimal.* tensors; humanoid still untouched.
  const Snapshot hopper_before = snapshot(model, adam, "bodies.hopper");
  ub.step(adam);
  EXPECT_FALSE(bit_equal(unimal_before, snapshot(model, adam, "bodies.unimal")));
  EXPECT_TRUE(bit_equal(hopper_before, snapshot(model, adam, "bodies.hopper")));
  EXPECT_TRUE(bit_equal(humanoid_before, snapshot(model, adam, "bodies.humanoid")));
}

TEST(ModelBodies, AnUnseenUnimalBodyRunsWithNoNewParameters) {
  const env::Morphology seen = test::unimal_like("unimal-seen", 6);
  OdmModel<S> model(small_config(), {family_of(seen, "unimal")});
  std::mt19937_64 rng(2);
  model.reset(rng);
  const Index before = nn::count_parameters(model);
  const env::Morphology unseen = test::unimal_like("unimal-unseen", 11, 1);
  ad::Graph<S> g;
  auto net = model.build(g, "unimal", unseen, 1, 3, HeadRows::last_step);
  const test::BatchData<S> d(unseen, 1, 3, 5);
  model.set_inputs(net, d.view());
  g.forward();
  EXPECT_EQ(nn::count_parameters(model), before);
  EXPECT_TRUE(net.action_mean.value().allFinite());
  EXPECT_EQ(net.action_mean.cols(), 24);
}

TEST(ModelBodies, ABatchOverfitsAndSteadyStepsAllocateNothing) {
  const env::Morphology hopper = test::hopper_like();
  OdmModel<S> model(small_config(), {family_of(hopper, "hopper")});
  std::mt19937_64 rng(3);
  model.reset(rng);
  optim::AdamW<S> adam(nn::parameters<S>(model), {.lr = 3e-3});
  TrainGraph t(model, "hopper", hopper, 4, 3, 50);
  t.g.forward();
  const double first = t.loss.value()(0, 0);
  for (int i = 0; i < 3; ++i) t.step(adam);
  {
    test::AllocationWindow window;
    t.step(adam);
    EXPECT_EQ(window.count(), 0) << "largest " << window.largest();
  }
  for (int i = 0; i < 2000; ++i) t.step(adam);
  t.g.forward();
  const double last = t.loss.value()(0, 0);
  EXPECT_LT(last, first / 50) << "first " << first << ", last " << last;
}

TEST(ModelBodies, PresetParameterCounts) {
  // The figures of docs/model.md.
  const env::Morphology hopper = test::hopper_like(), unimal = test::unimal_like("unimal", 12);
  for (const char* name : {"paper", "code"}) {
    OdmModel<S> h(preset(name), {family_of(hopper, "hopper")});
    OdmModel<S> u(preset(name), {family_of(unimal, "unimal")});
    const Index body_h = nn::count_parameters(h.body("hopper")), body_u = nn::count_parameters(u.body("unimal"));
    std::printf("preset %s: backbone %ld, hopper modules %ld (total %ld), unimal modules %ld (total %ld)\n",
                name, long(nn::count_parameters(h) - body_h), long(body_h), long(nn::count_parameters(h)),
                long(body_u), long(nn::count_parameters(u)));
    EXPECT_EQ(nn::count_parameters(h) - body_h, nn::count_parameters(u) - body_u);  // one backbone
    const bool paper = std::string(name) == "paper";
    EXPECT_EQ(nn::count_parameters(h), paper ? 3036178 : 3512722);  // docs/model.md's table
    EXPECT_EQ(nn::count_parameters(u), paper ? 3403425 : 4715553);
  }
}

}  // namespace
}  // namespace odm::model

namespace odm::model {
namespace {

// The Unimal family as the environments give it since the worlds (docs/design/0054): x = 1410,
// the height patch, on every task. Embed_x (1410 -> e) appears, MLP_s takes one more token of
// e, and Proj_s predicts the 1410 values too. The differences from x = 0 are checked against
// the layer sizes counted by hand (weights + biases) for both presets. x = 0 stays the family of
// the other tests here (a Unimal-shaped body without exteroception).
TEST(ModelBodies, UnimalWithHeightPatchParameterCounts) {
  RowMatrix<bool> obs = RowMatrix<bool>::Constant(12, 52, true), act = RowMatrix<bool>::Constant(12, 2, true);
  const env::Morphology flat = test::morphology_from_masks("unimal", obs, act, 0);
  const env::Morphology patch = test::morphology_from_masks("unimal", obs, act, 1410);
  for (const char* name : {"paper", "code"}) {
    OdmModel<S> a(preset(name), {family_of(flat, "unimal")}), b(preset(name), {family_of(patch, "unimal")});
    const Index body_a = nn::count_parameters(a.body("unimal")), body_b = nn::count_parameters(b.body("unimal"));
    std::printf("preset %s: unimal modules x = 0: %ld, x = 1410: %ld (total %ld)\n", name, long(body_a),
                long(body_b), long(nn::count_parameters(b)));
    const bool paper = std::string(name) == "paper";
    const long e = 128, h = 512, x = 1410;
    // Embed_x and Proj_s are one layer in both presets; MLP_s has a hidden layer of 512 in
    // `code` (its token MLP), none in `paper`.
    const long embed_x = x * e + e;
    const long mlp_s = paper ? e * e : e * h;  // the extra input token's weights
    const long proj_s = e * x + x;             // the extra outputs
    EXPECT_EQ(body_b - body_a, embed_x + mlp_s + proj_s);
    EXPECT_EQ(nn::count_parameters(b), paper ? 3782307 : 5143587);  // docs/model.md's table
  }
}

}  // namespace
}  // namespace odm::model
