// The Decision Transformer learns from data and follows its target return, in seconds: a small
// dataset of the pure C++ reacher (reacher2, 50-step episodes) made here by a Jacobian-transpose
// controller whose actions carry one of four constant offsets (0, 0.2, 0.4, 0.6: worse with each,
// and a systematic difference, which a return can tell apart, where zero-mean noise would only
// average out), a tiny DT trained offline on it, then played online through
// rl::evaluate. It must beat Random and track its target: a higher target gives a higher return,
// up to about the data's best.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>

#include "odm/env/planar_reacher.hpp"
#include "odm/env/time_limit.hpp"
#include "odm/env/vector_env.hpp"
#include "odm/model/decision_transformer.hpp"
#include "odm/offline/dt_trainer.hpp"
#include "odm/rl/dt_agent.hpp"
#include "odm/rl/evaluate.hpp"
#include "odm/rl/random_policy.hpp"

namespace {

using namespace odm;
using Reacher = env::TimeLimit<env::PlanarReacher>;
constexpr Index kLength = 50;

Reacher make_reacher(Index) { return Reacher(env::PlanarReacher{}, kLength); }

// Moves the fingertip towards the target: u = gain J^T (target - tip) - damping qvel, clipped.
void controller(const Eigen::VectorXd& o, Index K, double* a) {
  const double l = 0.21 / double(K), gain = 20, damping = 0.05;
  double phi[8], acc = 0;
  for (Index k = 0; k < K; ++k) phi[k] = acc += std::atan2(o[K + k], o[k]);
  const double ex = o[3 * K + 2], ey = o[3 * K + 3];  // fingertip - target
  for (Index j = 0; j < K; ++j) {
    double jx = 0, jy = 0;
    for (Index k = j; k < K; ++k) jx -= l * std::sin(phi[k]), jy += l * std::cos(phi[k]);
    a[j] = std::clamp(-gain * (jx * ex + jy * ey) - damping * o[2 * K + 2 + j], -1.0, 1.0);
  }
}

// Episodes of the controller with each offset in turn, and a little Gaussian noise.
data::Dataset noisy_expert_data(Index episodes_per_level) {
  const double offsets[] = {0.0, 0.2, 0.4, 0.6};
  Reacher e = make_reacher(0);
  const env::Morphology& m = e.morphology();
  data::Dataset d;
  d.body = m;
  d.pioneer = "jacobian-transpose controller with action offsets 0, 0.2, 0.4, 0.6";
  d.resize(4 * episodes_per_level * kLength);
  std::mt19937_64 rng(99);
  std::normal_distribution<double> n;
  Index row = 0;
  std::vector<double> a(std::size_t(m.flat_action_size()));
  for (double offset : offsets)
    for (Index ep = 0; ep < episodes_per_level; ++ep) {
      Eigen::VectorXd o = e.reset(rng()).flat;
      for (Index t = 0; t < kLength; ++t, ++row) {
        controller(o, m.joints, a.data());
        for (double& x : a) x = std::clamp(x + offset + 0.05 * n(rng), -1.0, 1.0);
        const env::Step& s = e.step(a);
        d.observations.row(row) = o.transpose().cast<float>();
        d.next_observations.row(row) = s.observation.flat.transpose().cast<float>();
        for (Index j = 0; j < m.flat_action_size(); ++j) d.actions(row, j) = float(a[std::size_t(j)]);
        d.rewards[row] = float(s.reward);
        d.terminals[std::size_t(row)] = s.terminated;
        d.timeouts[std::size_t(row)] = s.truncated || t + 1 == kLength;
        o = s.observation.flat;
      }
    }
  d.finish("reacher2 noisy expert");
  return d;
}

TEST(DecisionTransformerLearning, BeatsRandomAndFollowsItsTargetReturn) {
  const data::Dataset d = noisy_expert_data(60);
  // The mean return of the best level's episodes (the first quarter) and of the worst's (the last).
  const auto starts = d.episode_starts();
  const Index E = Index(starts.size()) - 1;
  auto level_mean = [&](Index level) {
    double sum = 0;
    for (Index e = level * E / 4; e < (level + 1) * E / 4; ++e)
      sum += d.rewards.segment(starts[std::size_t(e)], starts[std::size_t(e + 1)] - starts[std::size_t(e)]).cast<double>().sum();
    return sum / double(E / 4);
  };
  const double best = level_mean(0), worst = level_mean(3);

  model::DtConfig c;
  c.state_dim = d.body.flat_obs_size(), c.act_dim = d.body.flat_action_size();
  c.context = 8, c.width = 32, c.layers = 1, c.max_timestep = kLength, c.dropout = 0.1;
  model::DecisionTransformer<float> m(c);
  std::mt19937_64 init(1);
  m.reset(init);
  offline::DtTrainerConfig tc;
  tc.batch = 32, tc.lr = 1e-3, tc.warmup = 50, tc.return_scale = 0.1, tc.seed = 2;
  offline::DtTrainer<float> trainer(m, d, tc);
  double first = 0, last = 0;
  for (int i = 0; i < 600; ++i) {
    const auto r = trainer.step();
    if (i < 20) first += r.loss / 20;
    if (i >= 580) last += r.loss / 20;
  }
  EXPECT_LT(last, 0.5 * first) << "the action loss did not fall";

  const Index copies = 10, episodes = 30;
  env::VectorEnv<Reacher> venv(make_reacher, copies, 1);
  auto play = [&](double target) {
    rl::DtAgent<float> agent(m, venv.morphology(), d.statistics.obs_mean, d.statistics.obs_std, target,
                             tc.return_scale, copies);
    return rl::evaluate(venv, agent, episodes, 7, true).mean_return;
  };
  rl::RandomPolicy random(venv.morphology());
  const double random_return = rl::evaluate(venv, random, episodes, 7, false).mean_return;
  const double low = play(worst), mid = play(0.5 * (worst + best)), high = play(best);
  std::printf("data: worst level %.2f, best level %.2f; random %.2f; DT with target low %.2f, mid %.2f, high %.2f\n",
              worst, best, random_return, low, mid, high);
  EXPECT_GT(high, random_return + 10);
  EXPECT_GT(high, mid + 1);
  EXPECT_GT(mid, low + 1);
  EXPECT_GT(high, best - 3) << "the highest target should come near the data's best";
}

}  // namespace
