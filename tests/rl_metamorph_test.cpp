// MetaMorph over many bodies at once: the padded vector environment (env/multi_body_env.hpp)
// and the policy (rl/metamorph_actor_critic.hpp), on pure C++ reachers of different sizes.
//   * the layout: flags, padding, dropped slots, per-body episodes, bounds;
//   * a body with more limbs than the padding is refused by name;
//   * snapshots resume exactly, bodies and their environments included;
//   * double-precision gradients of both heads of a tiny model;
//   * learning (seconds): PPO with MetaMorph on 2- and 3-link reachers at once beats Random on
//     both, evaluated per body.
#include <gtest/gtest.h>

#include <chrono>
#include <cstdio>
#include <numbers>

#include "odm/ad/gradient_check.hpp"
#include "odm/ad/ops/gaussian.hpp"
#include "odm/env/normalize_observation.hpp"
#include "odm/env/multi_body_env.hpp"
#include "odm/env/planar_reacher.hpp"
#include "odm/env/time_limit.hpp"
#include "odm/rl/evaluate.hpp"
#include "odm/rl/metamorph_actor_critic.hpp"
#include "odm/rl/ppo.hpp"
#include "odm/rl/random_policy.hpp"
#include "support/error_of.hpp"

namespace odm::rl {
namespace {

using Reacher = env::TimeLimit<env::PlanarReacher>;
using Bodies = env::MultiBodyEnv<Reacher>;

Bodies::BodySpec reacher(Index links, Index steps = 50) {
  env::PlanarReacherConfig c;
  c.links = links;
  return {"reacher" + std::to_string(links), [c, steps](Index) { return Reacher(env::PlanarReacher{c}, steps); }};
}

TEST(MultiBodyEnv, PadsEachBodyIntoOneLayoutWithItsFlags) {
  Bodies venv({reacher(2), reacher(3)}, 4, 2);
  const env::PaddedLayout& l = venv.layout();
  EXPECT_EQ(l.tokens, 3);
  EXPECT_EQ(l.features, 3);
  EXPECT_EQ(l.slots, 1);
  EXPECT_EQ(l.extero, 5);
  EXPECT_EQ(venv.morphology().flat_obs_size(), 3 * 3 + 5 + 3 + 3);
  EXPECT_EQ(venv.morphology().flat_action_size(), 3);
  EXPECT_EQ(env::PaddedLayout::of(venv.morphology()).extero, 5);
  venv.reset(7);
  for (Index i = 0; i < 4; ++i) {
    const Index body = venv.body_of(i);
    EXPECT_EQ(body, i % 2);  // the first episodes go round the bodies
    const auto& f = venv.flat_observations().row(i);
    const Index links = body == 0 ? 2 : 3;
    for (Index k = 0; k < 3; ++k) {
      EXPECT_EQ(f[l.token_flags_begin() + k], k < links ? 1.0 : 0.0);
      EXPECT_EQ(f[l.action_flags_begin() + k], k < links ? 1.0 : 0.0);
    }
    for (Index c = 2 * 3; c < 3 * 3; ++c)
      if (links == 2) {
        EXPECT_EQ(f[c], 0.0) << "padded token of copy " << i;
      }
    // the body's own first observation, cell for cell
    env::PlanarReacherConfig rc;
    rc.links = links;
    Reacher alone(env::PlanarReacher{rc}, 50);
    const env::Observation& o = alone.reset(7 + std::uint64_t(i));
    for (Index k = 0; k < links; ++k)
      for (Index c = 0; c < 3; ++c) EXPECT_EQ(f[k * 3 + c], o.joints(k, c));
    for (Index e = 0; e < 5; ++e) EXPECT_EQ(f[l.extero_begin() + e], o.extero[e]);
  }
  // Episodes end after 50 steps; each is logged with its body; the copies draw new ones.
  RowMatrix<double> a = RowMatrix<double>::Constant(4, 3, 0.3);
  std::vector<env::BodyEpisode> episodes;
  for (int t = 0; t < 200; ++t) venv.step(a);
  venv.take_episodes(episodes);
  ASSERT_EQ(episodes.size(), 16u);
  int per_body[2] = {0, 0};
  for (const auto& e : episodes) {
    EXPECT_EQ(e.length, 50);
    ++per_body[e.body];
  }
  EXPECT_GT(per_body[0], 0);
  EXPECT_GT(per_body[1], 0);
  EXPECT_LE(venv.environments_built(), 2 * 4);  // pooled: a body never has more than the copies
  venv.take_episodes(episodes);
  EXPECT_EQ(episodes.size(), 16u);  // taken once
}

TEST(MultiBodyEnv, ABodyWithMoreLimbsThanThePaddingIsRefusedByName) {
  const std::string why = test::error_of<ValueError>([] { Bodies({reacher(2), reacher(4)}, 2, 1, 3); });
  EXPECT_NE(why.find("'reacher4' has 4 limbs"), std::string::npos) << why;
  EXPECT_NE(why.find("padding's 3"), std::string::npos) << why;
  EXPECT_NO_THROW(Bodies({reacher(2), reacher(4)}, 2, 1, 4));
  EXPECT_NE(test::error_of<ValueError>([] { Bodies({}, 2, 1); }).find("no bodies"), std::string::npos);
  Bodies venv({reacher(2), reacher(3)}, 2, 1);
  EXPECT_NE(test::error_of<ValueError>([&] { venv.set_sampling_weights({1.0, -1.0}); }).find("'reacher3'"),
            std::string::npos);
}

TEST(MultiBodyEnv, SnapshotResumesBodiesAndEpisodesExactly) {
  auto run = [](Bodies& v, int steps, std::vector<double>& trace) {
    RowMatrix<double> a(v.size(), 3);
    for (int t = 0; t < steps; ++t) {
      for (Index i = 0; i < a.size(); ++i) a.data()[i] = std::sin(0.37 * double(t) + double(i));
      v.step(a);
      for (Index i = 0; i < v.size(); ++i) trace.push_back(v.reward(i) + 100.0 * double(v.body_of(i)));
    }
  };
  Bodies a({reacher(2), reacher(3)}, 3, 2), b({reacher(2), reacher(3)}, 3, 1);
  a.reset(11);
  std::vector<double> warm, tail_a, tail_b;
  run(a, 77, warm);  // past an episode end: the copies have drawn bodies
  io::StateWriter w;
  a.save_snapshot(w);
  run(a, 120, tail_a);
  b.reset(999);
  io::StateReader r(w.data(), "snapshot");
  b.load_snapshot(r);
  run(b, 120, tail_b);
  EXPECT_EQ(tail_a, tail_b);
}

// A data-parallel rank's share (docs/design/0064): copies [2, 4) of 4, reset with their seeds,
// run the bodies and steps copies 2 and 3 run in one environment holding all 4 (3 bodies, so
// the first body of a copy depends on its global index).
TEST(MultiBodyEnv, ARanksShareOfTheCopiesRunsAsInOneProcess) {
  Bodies::BodySpec brief = reacher(2, 30);
  brief.name = "reacher2-30";
  const std::vector<Bodies::BodySpec> specs = {reacher(2), reacher(3), brief};
  Bodies all(specs, 4, 1), half(specs, 2, 1), wrong(specs, 2, 1);
  half.set_first_copy(2);
  all.reset(21), half.reset(21 + 2), wrong.reset(21 + 2);
  RowMatrix<double> a4(4, all.morphology().flat_action_size()), a2(2, all.morphology().flat_action_size());
  std::vector<double> want, got, unshifted;
  for (int t = 0; t < 140; ++t) {
    for (Index i = 0; i < a4.size(); ++i) a4.data()[i] = std::sin(0.37 * double(t) + double(i % a4.cols()) + double(i / a4.cols()));
    a2 = a4.bottomRows(2);
    all.step(a4), half.step(a2), wrong.step(a2);
    for (Index i = 0; i < 2; ++i) {
      want.push_back(all.reward(2 + i) + 100.0 * double(all.body_of(2 + i)));
      got.push_back(half.reward(i) + 100.0 * double(half.body_of(i)));
      unshifted.push_back(wrong.reward(i) + 100.0 * double(wrong.body_of(i)));
    }
  }
  EXPECT_EQ(got, want);
  EXPECT_NE(unshifted, want);  // without the offset copy 2 would start on body 0
  EXPECT_NE(test::error_of<ValueError>([&] { half.set_first_copy(-1); }).find("set_first_copy: -1 < 0"), std::string::npos);
}

env::Morphology tiny_layout() {
  Bodies venv({reacher(2), reacher(3)}, 2, 1);
  return venv.morphology();
}

TEST(MetamorphActorCritic, GradientsOfBothHeadsInDouble) {
  MetamorphConfig c;
  c.width = 4, c.layers = 2, c.ffn = 6, c.extero_width = 3;
  MetamorphActorCritic<double> p(tiny_layout(), c);
  std::mt19937_64 rng(5);
  p.reset(rng);
  for (const auto& np : p.parameters())  // off the small initial decoders: real curvature
    for (Index k = 0; k < np.size(); ++k) np.slot->value[k] += 0.3 * std::sin(double(k) + 0.7 * double(np.size()));
  const env::PaddedLayout l = p.layout();
  const Index B = 3;
  Eigen::MatrixXd obs = Eigen::MatrixXd::Zero(B, l.flat_obs_size());
  std::mt19937_64 draw(9);
  std::normal_distribution<double> nd;
  const Index links[B] = {2, 3, 2};
  for (Index b = 0; b < B; ++b) {
    for (Index k = 0; k < links[b]; ++k)
      for (Index f = 0; f < 3; ++f) obs(b, k * 3 + f) = nd(draw);
    for (Index k = links[b]; k < 3; ++k)
      for (Index f = 0; f < 3; ++f) obs(b, k * 3 + f) = 1e3;  // a padded token: must not count
    for (Index e = 0; e < l.extero; ++e) obs(b, l.extero_begin() + e) = nd(draw);
    for (Index k = 0; k < 3; ++k) obs(b, l.token_flags_begin() + k) = obs(b, l.action_flags_begin() + k) = k < links[b];
  }
  std::vector<ad::Slot<double>*> slots;
  for (const auto& np : p.parameters()) slots.push_back(np.slot);
  for (int head = 0; head < 3; ++head) {
    ad::GraphBuilder build = [&](ad::Graph<double>& g, const std::vector<ad::Var<double>>&) -> ad::Var<double> {
      auto net = p.build(g, B);
      p.set_observations(net, ObservationWindow<double>::single_step(p.morphology(), obs).view());
      if (head == 0) return net.heads.mean;
      if (head == 1) return net.heads.value;
      auto a = g.input(B, 3);
      a.assign(Eigen::MatrixXd::Constant(B, 3, 0.2));
      return g.let(ad::gaussian_log_prob(net.heads.mean, net.heads.log_std, a));
    };
    std::vector<ad::Slot<double>*> used;  // each head reaches its own network only
    for (const auto& np : p.parameters())
      if ((head == 1) == (np.name.rfind("v_net.", 0) == 0)) used.push_back(np.slot);
    const auto report = ad::check_gradients(build, {}, used);
    EXPECT_TRUE(report.ok) << "head " << head << "\n" << report.message;
  }
  // The padded token's garbage reaches nothing: the outputs are those of zeros there.
  ad::Graph<double> g1, g2;
  auto n1 = p.build(g1, B), n2 = p.build(g2, B);
  Eigen::MatrixXd clean = obs;
  for (Index b = 0; b < B; ++b)
    for (Index k = links[b]; k < 3; ++k) clean.block(b, k * 3, 1, 3).setZero();
  p.set_observations(n1, ObservationWindow<double>::single_step(p.morphology(), obs).view());
  p.set_observations(n2, ObservationWindow<double>::single_step(p.morphology(), clean).view());
  g1.forward(), g2.forward();
  EXPECT_LT((n1.heads.mean.value() - n2.heads.mean.value()).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_LT((n1.heads.value.value() - n2.heads.value.value()).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_EQ(n1.heads.mean.value()(0, 2), 0.0);  // body 2's missing slot
}

// One body's mean return, deterministic, in the layout of the training bodies.
template <class Agent>
double body_return(Index links, Agent& agent, const env::NormalizeObservation<Bodies>* stats,
                   bool deterministic) {
  Bodies eval({reacher(links)}, 8, 2, 3);
  if (stats == nullptr) return evaluate(eval, agent, 32, 500, deterministic).mean_return;
  env::NormalizeObservation<Bodies> norm(eval, stats->clip(), stats->epsilon(), stats->normalized_columns());
  norm.load_state(stats->state());
  norm.set_training(false);
  return evaluate(norm, agent, 32, 500, deterministic).mean_return;
}

TEST(MetamorphLearning, TwoReacherSizesAtOnceBeatRandomOnBoth) {
  Bodies train({reacher(2), reacher(3)}, 8, 2);
  PpoConfig c = PpoConfig::sb3();
  c.steps_per_env = 128;
  c.minibatch = 256;
  c.epochs = 4;
  c.lr = 1e-3;
  c.loss.clip_value = 0.2;
  env::NormalizeObservation<Bodies> norm(train, 10.0, 1e-8, train.layout().proprioception());
  MetamorphConfig mc;
  mc.width = 16, mc.layers = 1, mc.ffn = 32, mc.extero_width = 16;
  MetamorphActorCritic<float> policy(train.morphology(), mc);
  std::mt19937_64 init(0);
  policy.reset(init);
  Ppo ppo(norm, policy, c, 0);
  const auto start = std::chrono::steady_clock::now();
  ppo.learn(40 * ppo.buffer().samples(), [](const IterationStats& s) {
    if (s.iteration % 10 == 0)
      std::printf("  iteration %ld  steps %ld  ep_rew_mean %.2f\n", s.iteration, s.total_timesteps, s.ep_rew_mean);
    return true;
  });
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  for (Index links : {2, 3}) {
    Bodies probe({reacher(links)}, 8, 2, 3);
    RandomPolicy random(probe.morphology());
    const double r = body_return(links, random, nullptr, false);
    GaussianActor<MetamorphActorCritic<float>> actor(policy, 8);
    const double learned = body_return(links, actor, &norm, true);
    std::printf("reacher%ld: Random %.2f, MetaMorph (trained on both, %ld steps, %.1f s) %.2f\n", links, r,
                ppo.timesteps(), seconds, learned);
    EXPECT_GT(learned, r + 10.0) << "reacher" << links;
  }
}

// MetaMorph's schedule (utils/optimizer.py get_iter_lr): half cosine over the planned iterations,
// the first warmup_iterations scaled by a factor rising linearly from warmup_factor to 1.
TEST(MetamorphPreset, CosineLearningRateWithWarmUpAsMetaMorphComputesIt) {
  const PpoConfig m = PpoConfig::metamorph();
  EXPECT_EQ(m.steps_per_env, 2560);
  EXPECT_EQ(m.minibatch, 5120);
  EXPECT_EQ(m.epochs, 8);
  EXPECT_TRUE(m.cosine_lr && m.normalize_observations && m.normalize_rewards);
  EXPECT_EQ(m.loss.clip_value, 0.2);
  EXPECT_EQ(ppo_preset("metamorph").preset_name, "metamorph");
  Bodies venv({reacher(2)}, 2, 1);
  MetamorphConfig mc;
  mc.width = 4, mc.layers = 1, mc.ffn = 4, mc.extero_width = 2;
  MetamorphActorCritic<float> policy(venv.morphology(), mc);
  std::mt19937_64 init(0);
  policy.reset(init);
  PpoConfig c = m;
  c.steps_per_env = 8, c.minibatch = 16, c.epochs = 1, c.warmup_iterations = 2;
  Ppo ppo(venv, policy, c, 0);
  std::vector<double> lrs;
  ppo.learn(6 * 16, [&](const IterationStats& s) {
    lrs.push_back(s.learning_rate);
    return true;
  });
  ASSERT_EQ(lrs.size(), 6u);
  const double pi = std::numbers::pi;
  for (int i = 0; i < 6; ++i) {
    double expected = 0.5 * 3e-4 * (1 + std::cos(pi * i / 6.0));
    if (i < 2) expected *= 0.1 * (1 - i / 2.0) + i / 2.0;
    EXPECT_NEAR(lrs[std::size_t(i)], expected, 1e-12) << "iteration " << i;
  }
  PpoConfig both = m;
  both.anneal_lr = true;
  EXPECT_NE(test::error_of<ValueError>([&] { both.validate(); }).find("exclude"), std::string::npos);
}

}  // namespace
}  // namespace odm::rl
