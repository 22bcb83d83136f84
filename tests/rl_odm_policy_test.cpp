// The ODM model as PPO's policy (rl/odm_actor_critic.hpp): it is an ActorCritic, its flat heads
// are the model's grid at the body's flat action cells, PPO trains it on the reacher with no
// special case, a steady-state iteration (acting for N copies with one forward a step, and the
// minibatch updates) allocates nothing, and a resumed run continues bit for bit.
// Finetuning (docs/design/0066; in this file because it instantiates the same PPO and model, which
// is most of a test's compile time): the minimised loss is eta_1 L_PPO + eta_2 L_pretrain on the
// same minibatch windows, checked against the two losses computed apart (the PPO loss by the plain
// last-step policy network, the pretraining loss by an all-steps network whose inputs and targets
// are built here from the rollout buffer, not by the policy); windows carry each step's index
// within its episode across rollouts, in rollouts and in WindowedActor; a steady-state finetuning
// iteration allocates nothing; bad settings are named.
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
#include "odm/rl/windowed_actor.hpp"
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
  w.timesteps << 0, 0, 1, 0, 1, 2;  // each step's index within its episode (the window carries it)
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

// Acting follows the model's timestep origin (docs/design/0071): with `window` a window's episode
// steps 7, 8, 9 act as 0, 1, 2 (what pretraining gave such a model); with `episode` they are read.
TEST(OdmPolicy, TimestepsFollowTheModelsOrigin) {
  const env::Morphology body = test::tiny_body();
  for (const auto origin : {model::TimestepOrigin::window, model::TimestepOrigin::episode}) {
    model::ModelConfig c = test::tiny_config();
    c.timestep_buckets = 16;
    c.timestep_origin = origin;
    model::OdmModel<double> model(c, {model::family_of(body, "tiny")});
    std::mt19937_64 rng(5);
    model.reset(rng);
    OdmActorCritic<double> policy(model, "tiny", body);
    const Index T = 3;
    auto mean_for = [&](std::initializer_list<Index> steps) {
      ObservationWindow<double> w(body, 1, T);
      w.flat = test::random_matrix(T, body.flat_obs_size(), 8);
      w.previous_actions = test::random_matrix(T, body.flat_action_size(), 9);
      Index h = 0;
      for (Index s : steps) w.timesteps(0, h++) = s;
      ad::Graph<double> g;
      auto net = policy.build(g, 1);
      policy.set_observations(net, w.view());
      g.forward();
      return Eigen::MatrixXd(net.heads.mean.value());
    };
    const Eigen::MatrixXd late = mean_for({7, 8, 9}), early = mean_for({0, 1, 2});
    if (origin == model::TimestepOrigin::window) EXPECT_TRUE(late == early);
    else EXPECT_GT((late - early).cwiseAbs().maxCoeff(), 1e-6);
  }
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

TEST(Finetune, ObjectiveIsEta1PpoPlusEta2PretrainingOnTheSameWindows) {
  const Index copies = 4, limit = 7;  // episodes of 7 steps: windows start inside the rollout
  auto venv = reachers(copies, limit);
  const env::Morphology& m = venv->morphology();
  model::OdmModel<float> model(small_model(), {model::family_of(m, m.name)});
  std::mt19937_64 init(3);
  model.reset(init);
  const pretrain::LossWeights weights{0.8, 0.3};
  Policy policy(model, m.name, m);
  policy.with_pretraining_loss(weights);
  PpoConfig config = small_ppo();
  config.loss.ppo_weight = 0.7, config.loss.auxiliary_weight = 0.4;
  Ppo ppo(*venv, policy, config, 5);
  const IterationStats& st = ppo.iterate();  // the first rollout: every copy starts at step 0
  EXPECT_TRUE(std::isfinite(st.auxiliary_loss));
  const RolloutBuffer<float>& buffer = ppo.buffer();

  const Index T = model.window(), B = 12, K = m.joints, n = m.obs_per_joint, a = m.act_per_joint;
  std::vector<Index> rows(static_cast<std::size_t>(B));  // samples whose windows lie inside the rollout
  for (Index b = 0; b < B; ++b) rows[std::size_t(b)] = (T - 1 + b) * copies + b % copies;

  PpoMinibatch<Policy> combined(policy, m, B, config.loss);
  combined.gather(policy, buffer, rows, true);
  combined.graph.forward();

  Policy plain(model, m.name, m);
  PpoLossOptions plain_options = config.loss;
  plain_options.ppo_weight = 1, plain_options.auxiliary_weight = 0;
  PpoMinibatch<Policy> ppo_only(plain, m, B, plain_options);
  ppo_only.gather(plain, buffer, rows, true);
  ppo_only.graph.forward();

  // The pretraining loss on an all-steps network, inputs and targets from the buffer's rows.
  ad::Graph<float> g;
  model::OdmNetwork<float> net = model.build(g, m.name, m, B, T, model::HeadRows::all_steps);
  pretrain::PretrainLoss<float> reference(g, net, model.config().layout, weights);
  RowMatrix<float> obs = RowMatrix<float>::Zero(B * T * K, n), prev = RowMatrix<float>::Zero(B * T * K, a);
  RowMatrix<float> ext = RowMatrix<float>::Zero(B * T, m.extero), act = RowMatrix<float>::Zero(B * T, K * a);
  RowMatrix<bool> valid = RowMatrix<bool>::Constant(B, T, false);
  RowMatrix<Index> steps = RowMatrix<Index>::Zero(B, T);
  const auto observations = buffer.observations();
  for (Index b = 0; b < B; ++b) {
    const Index k = rows[std::size_t(b)], t = k / copies, i = k % copies;
    Index start = 0;  // the step the sample's episode began at
    for (Index u = 0; u < t; ++u)
      if (buffer.ends[std::size_t(u * copies + i)] != StepEnd::none) start = u + 1;
    for (Index h = 0; h < T; ++h) {
      const Index u = t - (T - 1 - h), r = b * T + h;
      if (u < start) continue;
      valid(b, h) = true;
      steps(b, h) = u - start;
      for (Index c = 0; c < m.flat_obs_size(); ++c) {
        const env::FlatObsEntry& e = m.flat_obs[std::size_t(c)];
        if (e.source == env::FlatObsEntry::Source::joint)
          obs(r * K + e.joint, e.feature) = observations(u * copies + i, c);
        else
          ext(r, e.feature) = observations(u * copies + i, c);
      }
      for (Index c = 0; c < m.flat_action_size(); ++c) {
        const auto [j, s] = m.flat_action[std::size_t(c)];
        act(r, j * a + s) = buffer.executed_action(u * copies + i)(c);
        if (u > start) prev(r * K + j, s) = buffer.executed_action((u - 1) * copies + i)(c);
      }
    }
  }
  ASSERT_FALSE(valid.all()) << "the test wants windows that reach before their episode";
  model.set_inputs(net, {obs, ext, prev, valid, steps});
  const Eigen::Map<const RowMatrix<float>> states(obs.data(), B * T, K * n);
  reference.set_targets(net, {act, states, ext, valid});
  g.forward();

  const double l_ppo = double(ppo_only.loss.total.value()(0, 0));
  const double l_pre = double(reference.total.value()(0, 0));
  EXPECT_GT(l_pre, 0);
  EXPECT_NEAR(double(combined.loss.total.value()(0, 0)), l_ppo, 1e-5 * (1 + std::abs(l_ppo)));
  EXPECT_NEAR(double(combined.auxiliary.value()(0, 0)), l_pre, 1e-5 * (1 + l_pre));
  EXPECT_NEAR(double(combined.objective.value()(0, 0)), 0.7 * l_ppo + 0.4 * l_pre,
              1e-5 * (1 + std::abs(l_ppo) + l_pre));
  // The imitation term: window step h's target is step h's executed action, as the buffer has it.
  EXPECT_NEAR(double(combined.net.pretraining->imitation.value()(0, 0)),
              double(reference.imitation.value()(0, 0)), 1e-6);
}

// The episode step of every sample, counted here from the rollouts' ends, across two rollouts
// whose episodes (7 steps) cross the rollout boundary (24 steps).
TEST(Finetune, WindowsCarryEachStepsIndexWithinItsEpisode) {
  const Index copies = 3;
  auto venv = reachers(copies, 7);
  const env::Morphology& m = venv->morphology();
  model::OdmModel<float> model(small_model(), {model::family_of(m, m.name)});
  std::mt19937_64 init(3);
  model.reset(init);
  Policy policy(model, m.name, m);
  Ppo ppo(*venv, policy, small_ppo(), 5);
  std::vector<Index> count(std::size_t(copies), 0);
  ObservationWindow<float> w(m, 1, model.window());
  for (int it = 0; it < 2; ++it) {
    ppo.iterate();
    const RolloutBuffer<float>& buf = ppo.buffer();
    for (Index t = 0; t < buf.steps(); ++t)
      for (Index i = 0; i < copies; ++i) {
        ASSERT_EQ(buf.episode_step(t, i), count[std::size_t(i)]) << "rollout " << it << " step " << t << " copy " << i;
        buf.fill_window(t, i, w, 0);
        for (Index h = 0; h < w.context(); ++h)
          if (w.valid(0, h)) {
            EXPECT_EQ(w.timesteps(0, h), count[std::size_t(i)] - (w.context() - 1 - h));
          }
        count[std::size_t(i)] = buf.ends[std::size_t(t * copies + i)] == StepEnd::none ? count[std::size_t(i)] + 1 : 0;
      }
  }
}

TEST(Finetune, WindowedActorCountsEpisodeSteps) {
  auto venv = reachers(2, 50);
  const env::Morphology& m = venv->morphology();
  model::OdmModel<float> model(small_model(), {model::family_of(m, m.name)});
  std::mt19937_64 init(3), rng(1);
  model.reset(init);
  Policy policy(model, m.name, m);
  WindowedActor<Policy> actor(policy, 2);
  RowMatrix<double> obs = RowMatrix<double>::Zero(2, m.flat_obs_size()), actions;
  for (int s = 0; s < 5; ++s) actor.act(obs, rng, true, actions);
  const Index H = actor.context();
  for (Index h = 0; h < H; ++h) EXPECT_EQ(actor.window().timesteps(0, h), 4 - (H - 1 - h));
  actor.episode_ended(0);
  actor.act(obs, rng, true, actions);
  EXPECT_EQ(actor.window().timesteps(0, H - 1), 0);
  EXPECT_FALSE(actor.window().valid(0, H - 2));
  EXPECT_EQ(actor.window().timesteps(1, H - 1), 5);
}

TEST(Finetune, SteadyIterationsAllocateNothing) {
  auto venv = reachers(4, 20);
  const env::Morphology& m = venv->morphology();
  model::OdmModel<float> model(small_model(), {model::family_of(m, m.name)});
  std::mt19937_64 init(3);
  model.reset(init);
  Policy policy(model, m.name, m);
  policy.with_pretraining_loss({});
  PpoConfig config = small_ppo();
  config.loss.auxiliary_weight = 1e-5;
  Ppo ppo(*venv, policy, config, 5);
  ppo.iterate();
  ppo.iterate();
  test::AllocationWindow window;
  ppo.iterate();
  EXPECT_EQ(window.count(), 0) << "largest " << window.largest();
}

TEST(Finetune, AnAuxiliaryWeightWithoutTheLossIsRefusedByName) {
  auto venv = reachers(2, 20);
  const env::Morphology& m = venv->morphology();
  model::OdmModel<float> model(small_model(), {model::family_of(m, m.name)});
  Policy policy(model, m.name, m);
  PpoConfig config = small_ppo();
  config.loss.auxiliary_weight = 1e-5;
  try {
    Ppo ppo(*venv, policy, config, 5);
    FAIL() << "no error";
  } catch (const ValueError& e) {
    EXPECT_NE(std::string(e.what()).find("auxiliary_weight (eta_2) is 0.000010, but the policy for body"),
              std::string::npos) << e.what();
  }
  config.loss.auxiliary_weight = -1;
  EXPECT_THROW(config.validate(), ValueError);
}

}  // namespace
}  // namespace odm::rl
