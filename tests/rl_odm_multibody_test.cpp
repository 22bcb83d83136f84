// ODM on many bodies at once (docs/design/0068, issue 16 point 3): rl::OdmActorCritic over a
// padded layout (env::MultiBodyEnv of a 2- and a 3-link reacher: K 3, n 3, m 1, x 5), each
// sample read as its own body.
//   * garbage in a 2-link sample's padded limb (its observation cells, its previous and executed
//     action slot) changes nothing of any sample's action mean, log-std, value, pretraining loss
//     or that loss's gradient, in the training network and in the acting network;
//   * each sample reads as its body alone: the padded network's outputs for a sample equal those
//     of a policy that knows only that sample's body (its masks and prompt, not the layout's);
//   * a padded slot's mean and log-std are 0; acting equals the training network;
//   * bodies the flags cannot tell apart but with other cells are refused by name;
//   * PPO with the pretraining loss runs on the padded layout (finite, nothing refused).
// Float only: the model's double instantiation is the gradient test's.
#include <gtest/gtest.h>

#include <random>

#include "odm/env/multi_body_env.hpp"
#include "odm/env/planar_reacher.hpp"
#include "odm/env/time_limit.hpp"
#include "odm/rl/observation_window.hpp"
#include "odm/rl/odm_actor_critic.hpp"
#include "odm/rl/ppo.hpp"
#include "support/error_of.hpp"
#include "support/model_fixture.hpp"

namespace odm::rl {
namespace {

using Reacher = env::TimeLimit<env::PlanarReacher>;
using Bodies = env::MultiBodyEnv<Reacher>;
using Policy = OdmActorCritic<float>;
using Model = model::OdmModel<float>;

Bodies::BodySpec reacher(Index links, Index steps = 50) {
  env::PlanarReacherConfig c;
  c.links = links;
  return {"reacher" + std::to_string(links), [c, steps](Index) { return Reacher(env::PlanarReacher{c}, steps); }};
}
std::vector<env::Morphology> morphologies(const Bodies& v) {
  std::vector<env::Morphology> m;
  for (Index b = 0; b < v.bodies(); ++b) m.push_back(v.body_morphology(b));
  return m;
}
model::ModelConfig config() {
  model::ModelConfig c = test::tiny_config();
  c.width = 8;
  c.timestep_buckets = 32;
  return c;
}

// Windows of 4 copies (bodies 2, 3, 2, 3 links) over T steps of random actions.
struct Windows {
  ObservationWindow<float> w;
  RowMatrix<float> executed;  // B x K m: each window's current action
};
Windows rollout(Bodies& venv, Index T, std::uint64_t seed) {
  const Index B = venv.size(), na = venv.morphology().flat_action_size();
  Windows out{ObservationWindow<float>(venv.morphology(), B, T), RowMatrix<float>::Zero(B, na)};
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> noise(0, 0.5);
  venv.reset(seed);
  RowMatrix<double> a(B, na);
  for (Index h = 0; h < T; ++h) {
    for (Index b = 0; b < B; ++b) {
      out.w.flat.row(b * T + h) = venv.flat_observations().row(b).cast<float>();
      out.w.timesteps(b, h) = h;
      if (h > 0) out.w.previous_actions.row(b * T + h) = a.row(b).cast<float>();
    }
    for (Index i = 0; i < a.size(); ++i) a.data()[i] = noise(rng);
    if (h + 1 < T) venv.step(a);
  }
  out.executed = a.cast<float>();
  return out;
}

// Garbage in the third limb (token 2, slot 2) of the 2-link samples (copies 0 and 2).
void spoil_padding(Windows& d, Index T) {
  std::mt19937_64 rng(99);
  std::uniform_real_distribution<float> big(-1e3f, 1e3f);
  for (Index b : {Index(0), Index(2)}) {
    for (Index h = 0; h < T; ++h) {
      for (Index c = 6; c < 9; ++c) d.w.flat(b * T + h, c) = big(rng);
      d.w.previous_actions(b * T + h, 2) = big(rng);
    }
    d.executed(b, 2) = big(rng);
  }
}

struct Outputs {
  RowMatrix<float> mean, log_std, value, loss;
  std::vector<RowMatrix<float>> grads;
};
Outputs train_outputs(Model& model, Policy& policy, const Windows& d) {
  ad::Graph<float> g;
  auto net = policy.build(g, d.w.batch());
  policy.set_observations(net, d.w.view());
  policy.set_auxiliary_targets(net, d.w.view(), d.executed);
  g.forward();
  for (auto& p : policy.parameters()) std::fill_n(p.slot->grad, p.size(), 0.f);
  g.backward(net.auxiliary);
  Outputs o{net.heads.mean.value(), net.heads.log_std.value(), net.heads.value.value(), net.auxiliary.value(), {}};
  for (auto& p : model.parameters_for(policy.family()))
    o.grads.push_back(Eigen::Map<RowMatrix<float>>(p.slot->grad, p.slot->rows, p.slot->cols));
  return o;
}
Outputs acting_outputs(Policy& policy, const Windows& d) {
  auto acting = policy.build_acting(d.w.batch());
  acting->forward(d.w.view());
  const PolicyHeads<float>& h = acting->heads();
  return {h.mean.value(), h.log_std.value(), h.value.value(), {}, {}};
}

class OdmMultiBody : public ::testing::Test {
 protected:
  OdmMultiBody()
      : venv({reacher(2), reacher(3)}, 4, 1),
        model(config(), {model::family_of(venv.layout(), "reachers")}) {
    std::mt19937_64 rng(3);
    model.reset(rng);
    nn::initialize(model, rng, {{"bodies.reachers.log_std", nn::Init::uniform(0.5)}});
  }
  Bodies venv;
  Model model;
};

TEST_F(OdmMultiBody, GarbageInAPaddedLimbChangesNothingOfAnySample) {
  // The family is the layout's shape with the bodies' exteroception: K 3, n 3, m 1, x 5.
  ASSERT_EQ(model.family(0).extero, 5);
  Policy policy(model, "reachers", venv.morphology(), morphologies(venv));
  policy.with_pretraining_loss({1.0, 0.1});
  ASSERT_EQ(policy.bodies().size(), 2u);
  const Index T = model.window();
  Windows clean = rollout(venv, T, 5), spoiled = clean;
  spoil_padding(spoiled, T);
  ASSERT_NE(clean.w.flat, spoiled.w.flat);

  const Outputs a = train_outputs(model, policy, clean), b = train_outputs(model, policy, spoiled);
  EXPECT_EQ(a.mean, b.mean);
  EXPECT_EQ(a.log_std, b.log_std);
  EXPECT_EQ(a.value, b.value);
  EXPECT_EQ(a.loss, b.loss);
  ASSERT_EQ(a.grads.size(), b.grads.size());
  for (std::size_t i = 0; i < a.grads.size(); ++i) EXPECT_EQ(a.grads[i], b.grads[i]) << "parameter " << i;
  const Outputs c = acting_outputs(policy, clean), d = acting_outputs(policy, spoiled);
  EXPECT_EQ(c.mean, d.mean);
  EXPECT_EQ(c.log_std, d.log_std);
  EXPECT_EQ(c.value, d.value);

  // The padded slot is a constant: mean 0, log-std 0; the 3-link samples' is the parameter's.
  for (Index s : {Index(0), Index(2)}) {
    EXPECT_EQ(a.mean(s, 2), 0.f);
    EXPECT_EQ(a.log_std(s, 2), 0.f);
  }
  for (Index s : {Index(1), Index(3)}) {
    EXPECT_NE(a.mean(s, 2), 0.f);
    EXPECT_NE(a.log_std(s, 2), 0.f);
  }
  // Acting (the cached acting network) gives the training network's heads.
  EXPECT_TRUE(c.mean.isApprox(a.mean, 1e-5f)) << c.mean << "\n" << a.mean;
  EXPECT_TRUE(c.value.isApprox(a.value, 1e-5f));
  EXPECT_EQ(c.log_std, a.log_std);
}

TEST_F(OdmMultiBody, EachSampleReadsAsItsBodyAlone) {
  Policy both(model, "reachers", venv.morphology(), morphologies(venv));
  both.with_pretraining_loss({1.0, 0.1});
  const Index T = model.window();
  const Windows d = rollout(venv, T, 11);
  const Outputs all = train_outputs(model, both, d);
  for (Index body = 0; body < 2; ++body) {
    // A policy of the one body (one morphology: its masks are the network's constants).
    Policy alone(model, "reachers", venv.morphology(), {venv.body_morphology(body)});
    alone.with_pretraining_loss({1.0, 0.1});
    Windows mine{ObservationWindow<float>(venv.morphology(), 2, T), RowMatrix<float>(2, 3)};
    for (Index j = 0; j < 2; ++j) {
      const Index b = body + 2 * j;  // copies body, body + 2 run it
      mine.w.flat.middleRows(j * T, T) = d.w.flat.middleRows(b * T, T);
      mine.w.previous_actions.middleRows(j * T, T) = d.w.previous_actions.middleRows(b * T, T);
      mine.w.timesteps.row(j) = d.w.timesteps.row(b);
      mine.executed.row(j) = d.executed.row(b);
    }
    const Outputs one = train_outputs(model, alone, mine);
    for (Index j = 0; j < 2; ++j) {
      const Index b = body + 2 * j;
      EXPECT_TRUE(one.mean.row(j).isApprox(all.mean.row(b), 1e-5f)) << "body " << body;
      EXPECT_TRUE(one.value.row(j).isApprox(all.value.row(b), 1e-5f)) << "body " << body;
      EXPECT_EQ(one.log_std.row(0), all.log_std.row(b));
    }
  }
  // The prompt is each body's: the 2-link body read as the 3-link one (flags forced) differs.
  Windows forced = d;
  const env::PaddedLayout& l = venv.layout();
  for (Index h = 0; h < T; ++h) {
    forced.w.flat(h, l.token_flags_begin() + 2) = 1.f;
    forced.w.flat(h, l.action_flags_begin() + 2) = 1.f;
  }
  const Outputs f = train_outputs(model, both, forced);
  EXPECT_NE(f.value(0, 0), all.value(0, 0));
  EXPECT_EQ(f.value.row(1), all.value.row(1));
}

TEST_F(OdmMultiBody, BodiesTheFlagsCannotTellApartAreRefusedByName) {
  std::vector<env::Morphology> bodies = morphologies(venv);
  env::Morphology twin = bodies[0];
  twin.name = "reacher2-twin";
  twin.obs_mask(1, 2) = false;  // the same limbs and slots, one observation cell less
  twin.flat_obs.erase(std::find_if(twin.flat_obs.begin(), twin.flat_obs.end(), [](const env::FlatObsEntry& e) {
    return e.source == env::FlatObsEntry::Source::joint && e.joint == 1 && e.feature == 2;
  }));
  bodies.push_back(twin);
  const std::string why = test::error_of([&] { Policy p(model, "reachers", venv.morphology(), bodies); });
  EXPECT_NE(why.find("'planar_reacher2' and 'reacher2-twin' have the same token and action flags"), std::string::npos) << why;
}

TEST_F(OdmMultiBody, PpoWithThePretrainingLossRunsOnThePaddedLayout) {
  Policy policy(model, "reachers", venv.morphology(), morphologies(venv));
  policy.with_pretraining_loss({1.0, 0.1});
  PpoConfig c = PpoConfig::sb3();
  c.steps_per_env = 16;
  c.minibatch = 32;
  c.epochs = 1;
  c.loss.auxiliary_weight = 1e-2;
  Ppo ppo(venv, policy, c, 1);
  ppo.learn(128, [&](const IterationStats& s) {
    EXPECT_TRUE(std::isfinite(s.loss));
    EXPECT_TRUE(std::isfinite(s.auxiliary_loss));
    EXPECT_GT(s.auxiliary_loss, 0);
    return true;
  });
  EXPECT_EQ(ppo.timesteps(), 128);
}

}  // namespace
}  // namespace odm::rl
