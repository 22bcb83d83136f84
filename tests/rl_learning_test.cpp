// PPO learns, with fixed seeds, in a few seconds, on the pure C++ 2-link reacher (50-step
// episodes) with the SB3 preset as SB3 runs it (observation and reward normalisation, clip 10),
// only the rollout shortened to 256 steps x 8 copies per iteration. Printed and checked:
//   * default reacher (control cost 1): from the Random baseline (about -44) to better than -20;
//   * reacher with control cost 0.1: better than doing nothing (zero torque), i.e. it reaches;
//   * a one-step contextual bandit (reward -(a - s)^2): the mean action tracks the observation.
// Evaluation is deterministic, on separate copies, with the training normaliser's statistics
// frozen.
#include <gtest/gtest.h>

#include <chrono>
#include <cstdio>

#include "odm/env/normalize_observation.hpp"
#include "odm/env/planar_reacher.hpp"
#include "odm/env/scale_reward.hpp"
#include "odm/env/time_limit.hpp"
#include "odm/env/vector_env.hpp"
#include "odm/rl/evaluate.hpp"
#include "odm/rl/mlp_actor_critic.hpp"
#include "odm/rl/ppo.hpp"
#include "odm/rl/random_policy.hpp"

namespace odm::rl {
namespace {

using Reacher = env::TimeLimit<env::PlanarReacher>;
using Vec = env::VectorEnv<Reacher>;

struct ZeroAction {  // "do nothing": the reference a reaching policy must beat
  void act(const RowMatrix<double>& obs, std::mt19937_64&, bool, RowMatrix<double>& a) const {
    a.setZero(obs.rows(), 2);
  }
};

struct Outcome {
  double random, zero, learned, seconds;
  long steps;
};

Outcome train_reacher(double control_cost, long iterations) {
  env::PlanarReacherConfig rc;
  rc.control_cost = control_cost;
  auto make = [rc](Index) { return Reacher(env::PlanarReacher{rc}, 50); };
  Vec train_env(make, 8, 2), eval_env(make, 8, 2);
  Outcome out{};
  RandomPolicy random(eval_env.morphology());
  out.random = evaluate(eval_env, random, 48, 1000, false).mean_return;
  ZeroAction zero;
  out.zero = evaluate(eval_env, zero, 48, 1000, true).mean_return;

  PpoConfig c = PpoConfig::sb3();
  c.steps_per_env = 256;
  env::NormalizeObservation<Vec> obs_norm(train_env, c.normalization_clip);
  env::ScaleReward<env::NormalizeObservation<Vec>> reward_norm(obs_norm, c.gamma,
                                                                c.normalization_clip);
  MlpActorCritic<float> policy(train_env.morphology());
  std::mt19937_64 init(0);
  policy.reset(init);
  Ppo ppo(reward_norm, policy, c, 0);
  const auto start = std::chrono::steady_clock::now();
  ppo.learn(iterations * ppo.buffer().samples(), [](const IterationStats& s) {
    if (s.iteration % 20 == 0)
      std::printf("  iteration %ld  steps %ld  ep_rew_mean %.2f  std %.3f  approx_kl %.4f\n",
                  s.iteration, s.total_timesteps, s.ep_rew_mean, s.std, s.approx_kl);
    return true;
  });
  out.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  out.steps = ppo.timesteps();

  env::NormalizeObservation<Vec> eval_norm(eval_env, c.normalization_clip);
  eval_norm.load_state(obs_norm.state());
  eval_norm.set_training(false);
  GaussianActor<MlpActorCritic<float>> actor(policy, eval_env.size());
  out.learned = evaluate(eval_norm, actor, 48, 1000, true).mean_return;
  std::printf("control cost %.1f: random %.2f, zero torque %.2f, PPO (sb3 preset) after %ld steps "
              "in %.1f s: %.2f\n",
              control_cost, out.random, out.zero, out.steps, out.seconds, out.learned);
  return out;
}

TEST(PpoLearning, ReacherFromRandomToAClearThreshold) {
  const Outcome o = train_reacher(1.0, 60);
  EXPECT_LT(o.random, -35.0);  // the baseline is what it should be
  EXPECT_GT(o.learned, -20.0);
}

TEST(PpoLearning, CheapControlReacherLearnsToReach) {
  const Outcome o = train_reacher(0.1, 60);
  EXPECT_GT(o.learned, o.zero + 1.0);
}

// One step per episode: observation s ~ U(-0.8, 0.8), reward -(a - s)^2.
struct Bandit {
  env::Morphology m;
  env::Step s;
  std::mt19937_64 rng;
  Bandit() {
    m.name = "bandit";
    m.joints = m.obs_per_joint = m.act_per_joint = 1;
    m.obs_mask = m.act_mask = RowMatrix<bool>::Constant(1, 1, true);
    m.parent = {-1};
    m.joint_names = {"j"};
    m.flat_action = {{0, 0}};
    m.flat_obs = {{env::FlatObsEntry::Source::joint, 0, 0}};
    m.action_low = Eigen::VectorXd::Constant(1, -1);
    m.action_high = Eigen::VectorXd::Constant(1, 1);
    s.observation.resize(m);
  }
  const env::Morphology& morphology() const { return m; }
  const env::Observation& reset(std::uint64_t seed) {
    rng.seed(seed);
    s.observation.joints(0, 0) = std::uniform_real_distribution<double>(-0.8, 0.8)(rng);
    s.observation.flatten(m);
    return s.observation;
  }
  const env::Step& step(std::span<const double> a) {
    const double d = a[0] - s.observation.joints(0, 0);
    s.reward = -d * d;
    s.terminated = true;
    return s;
  }
};

TEST(PpoLearning, BanditMeanTracksTheObservation) {
  env::VectorEnv<Bandit> venv([](Index) { return Bandit(); }, 8, 1);
  MlpActorCritic<float> policy(venv.morphology());
  std::mt19937_64 init(0);
  policy.reset(init);
  PpoConfig c = PpoConfig::sb3();
  c.steps_per_env = 256;
  Ppo ppo(venv, policy, c, 0);
  ppo.learn(30 * 2048, [](const IterationStats&) { return true; });
  GaussianActor<MlpActorCritic<float>> actor(policy, 5);
  RowMatrix<double> obs(5, 1), a;
  obs << -0.6, -0.3, 0.0, 0.3, 0.6;
  std::mt19937_64 rng(0);
  actor.act(obs, rng, true, a);
  std::printf("bandit: mean actions %.3f %.3f %.3f %.3f %.3f for s = -0.6 .. 0.6, ep_rew_mean %.4f\n",
              a(0, 0), a(1, 0), a(2, 0), a(3, 0), a(4, 0), ppo.stats().ep_rew_mean);
  EXPECT_LT((a - obs).cwiseAbs().maxCoeff(), 0.1);
  EXPECT_GT(ppo.stats().ep_rew_mean, -0.02);  // from about -0.55 at the start
}

}  // namespace
}  // namespace odm::rl
