// The ODM model as PPO's policy (rl/odm_actor_critic.hpp): it is an ActorCritic, its flat heads
// are the model's grid at the body's flat action cells, PPO trains it on the reacher with no
// special case, a steady-state iteration (acting for N copies with one forward a step, and the
// minibatch updates) allocates nothing, and a resumed run continues bit for bit.
#include "support/allocation_counter.hpp"  // first: replaces the allocators

#include <gtest/gtest.h>

#include <filesystem>

#include "odm/env/planar_reacher.hpp"
#include "odm/env/time_limit.hpp"
#include "odm/env/vector_env.hpp"
#include "odm/io/checkpoint.hpp"
#include "odm/rl/odm_actor_critic.hpp"
#include "odm/rl/observation_window.hpp"
#include "odm/rl/ppo.hpp"
#include "support/model_fixture.hpp"
#include "support/test_support.hpp"

namespace odm::rl {
namespace {
using Reacher = env::TimeLimit<env::PlanarReacher>;
using ReacherVec = env::VectorEnv<Reacher>;
using Policy = OdmActorCritic<float>;

std::unique_ptr<ReacherVec> reachers(Index copies, Index time_limit = 20) {
  return std::make_unique<ReacherVec>(
      [time_limit](Index) { return Reacher(env::PlanarReacher{}, time_limit); }, copies, 1);
}
PpoConfig small_ppo() {
  PpoConfig c = PpoConfig::sb3();
  c.steps_per_env = 24;
  c.minibatch = 40;  // 96 samples: two full minibatches and a tail of 16
  c.epochs = 2;
  return c;
}
model::ModelConfig small_model() {
  model::ModelConfig c = test::tiny_config();
  c.width = 8;
  c.timestep_buckets = 32;
  return c;
}

TEST(OdmPolicy, FlatHeadsAreTheGridAtTheBodysCells) {
  const env::Morphology body = test::tiny_body();
  model::OdmModel<double> model(test::tiny_config(), {model::family_of(body, "tiny")});
  std::mt19937_64 rng(4);
  model.reset(rng);
  nn::initialize(model, rng, {{"bodies.tiny.log_std", nn::Init::uniform(0.5)}});
  OdmActorCritic<double> policy(model, "tiny", body);
  const Index B = 2, T = 3;
  ObservationWindow<double> w(body, B, T);
  const Eigen::MatrixXd flat = test::random_matrix(B * T, body.flat_obs_size(), 8);
  const Eigen::MatrixXd prev = test::random_matrix(B * T, body.flat_action_size(), 9);
  w.flat = flat, w.previous_actions = prev;
  w.valid(0, 0) = false;
  w.flat.row(0).setZero(), w.previous_actions.row(0).setZero(), w.previous_actions.row(1).setZero();
  w.previous_actions.row(B * T / 2).setZero();  // h = 0 of sample 1: outside the window
  ad::Graph<double> g;
  auto net = policy.build(g, B);
  policy.set_observations(net, w.view());
  g.forward();

  // The same batch written as grids by hand, through the model directly.
  test::BatchData<double> d(body, B, T, 1);
  d.observations.setZero(), d.exteroception.setZero(), d.previous_actions.setZero();
  for (Index r = 0; r < B * T; ++r) {
    for (Index i = 0; i < body.flat_obs_size(); ++i) {
      const auto& e = body.flat_obs[std::size_t(i)];
      if (e.source == env::FlatObsEntry::Source::joint) d.observations(r * 3 + e.joint, e.feature) = w.flat(r, i);
      else d.exteroception(r, e.feature) = w.flat(r, i);
    }
    for (Index i = 0; i < body.flat_action_size(); ++i)
      d.previous_actions(r * 3 + body.flat_action[std::size_t(i)].first,
                         body.flat_action[std::size_t(i)].second) = w.previous_actions(r, i);
  }
  d.valid = w.valid;
  d.timesteps << 0, 0, 1, 0, 1, 2;
  ad::Graph<double> g2;
  auto direct = model.build(g2, "tiny", body, B, T, model::HeadRows::last_step);
  model.set_inputs(direct, d.view());
  g2.forward();
  for (Index i = 0; i < body.flat_action_size(); ++i) {
    const auto [j, s] = body.flat_action[std::size_t(i)];
    for (Index b = 0; b < B; ++b)
      EXPECT_EQ(net.heads.mean.value()(b, i), direct.action_mean.value()(b, j * 2 + s));
    EXPECT_EQ(net.heads.log_std.value()(0, i), direct.log_std.value()(0, j * 2 + s));
  }
  EXPECT_TRUE(RowMatrix<double>(net.heads.value.value()) == RowMatrix<double>(direct.value.value()));
}

TEST(OdmPolicy, UnknownFamilyIsRefusedByName) {
  const env::Morphology body = test::tiny_body();
  model::OdmModel<float> model(test::tiny_config(), {model::family_of(body, "tiny")});
  try {
    Policy p(model, "hopper", body);
    FAIL();
  } catch (const ValueError& e) {
    EXPECT_NE(std::string(e.what()).find("no modules for body family 'hopper'"), std::string::npos);
  }
}

std::vector<RowMatrix<float>> values_of(Policy& p) {
  std::vector<RowMatrix<float>> out;
  for (auto& q : p.parameters()) out.emplace_back(Eigen::Map<const RowMatrix<float>>(q.slot->value, q.slot->rows, q.slot->cols));
  return out;
}

TEST(OdmPolicy, PpoTrainsItAndSteadyIterationsAllocateNothing) {
  auto venv = reachers(4);
  const env::Morphology& m = venv->morphology();
  model::OdmModel<float> model(small_model(), {model::family_of(m, m.name)});
  std::mt19937_64 init(3);
  model.reset(init);
  Policy policy(model, m.name, m);
  Ppo ppo(*venv, policy, small_ppo(), 5);
  const auto before = values_of(policy);
  const IterationStats s1 = ppo.iterate();
  EXPECT_TRUE(std::isfinite(s1.value_loss) && std::isfinite(s1.policy_gradient_loss));
  EXPECT_NE(values_of(policy), before);
  ppo.iterate();
  test::AllocationWindow window;
  ppo.iterate();
  EXPECT_EQ(window.count(), 0) << "largest " << window.largest();
}

void resumed_run_continues_bit_for_bit(Index time_limit) {
  const auto path = std::filesystem::temp_directory_path() / "odm_policy_resume.safetensors";
  std::vector<RowMatrix<float>> expected;
  auto make = [](ReacherVec& v, model::OdmModel<float>& mo) { return Policy(mo, v.morphology().name, v.morphology()); };
  {
    auto venv = reachers(4, time_limit);
    model::OdmModel<float> mo(small_model(), {model::family_of(venv->morphology(), venv->morphology().name)});
    std::mt19937_64 init(3);
    mo.reset(init);
    Policy policy = make(*venv, mo);
    Ppo ppo(*venv, policy, small_ppo(), 5);
    for (int i = 0; i < 3; ++i) ppo.iterate();
    expected = values_of(policy);
  }
  std::string state;
  {
    auto venv = reachers(4, time_limit);
    model::OdmModel<float> mo(small_model(), {model::family_of(venv->morphology(), venv->morphology().name)});
    std::mt19937_64 init(3);
    mo.reset(init);
    Policy policy = make(*venv, mo);
    Ppo ppo(*venv, policy, small_ppo(), 5);
    ppo.iterate(), ppo.iterate();
    io::StateWriter w;
    ppo.save_state(w);
    venv->save_snapshot(w);
    state = w.text();
    io::save_checkpoint<float>(path.string(), policy, ppo.optimizer());
  }
  auto venv = reachers(4, time_limit);
  model::OdmModel<float> mo(small_model(), {model::family_of(venv->morphology(), venv->morphology().name)});
  Policy policy = make(*venv, mo);
  Ppo ppo(*venv, policy, small_ppo(), 5);
  io::load_checkpoint<float>(path.string(), policy, ppo.optimizer());
  auto r = io::StateReader::from_text(state, "test state");
  ppo.load_state(r, /*environment_restored=*/true);
  venv->load_snapshot(r);
  r.finish();
  ppo.iterate();
  EXPECT_EQ(values_of(policy), expected);
  std::filesystem::remove(path);
}

// Episodes of 20 steps: truncations in every rollout of 24 steps.
TEST(OdmPolicy, AResumedRunContinuesBitForBit) { resumed_run_continues_bit_for_bit(20); }
// No episode ends in the run: every window at the resume reaches back before the checkpoint,
// and the resumed run's acting network rebuilds its cached tokens from the saved windows.
TEST(OdmPolicy, AResumedRunContinuesBitForBitWithoutEpisodeEnds) {
  resumed_run_continues_bit_for_bit(1000);
}

}  // namespace
}  // namespace odm::rl
