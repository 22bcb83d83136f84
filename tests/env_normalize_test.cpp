// Vector-level normalisation: RunningMeanStd against a direct computation, NormalizeObservation
// (statistics, clipping, grid/flat agreement, freezing, checkpoint state) and ScaleReward
// against hand computations.
#include "support/allocation_counter.hpp"  // first: replaces the allocators

#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <cstdlib>
#include <limits>
#include <new>
#include <random>
#include <vector>

#include "odm/env/normalize_observation.hpp"
#include "odm/env/planar_reacher.hpp"
#include "odm/env/scale_reward.hpp"
#include "odm/env/time_limit.hpp"
#include "odm/env/vector_env.hpp"


namespace odm::env {
namespace {

using Body = TimeLimit<PlanarReacher>;

Body body(Index limit) {
  PlanarReacherConfig c;
  c.links = 3;
  c.passive_wrist = true;  // masked cells: the grid rewrite must keep them 0
  return Body(PlanarReacher(c), limit);
}

RowMatrix<double> normalize_actions_at(int t, Index copies, Index na) {
  std::mt19937_64 rng(500 + std::uint64_t(t));
  std::uniform_real_distribution<double> u(-1, 1);
  RowMatrix<double> a(copies, na);
  for (Index i = 0; i < a.size(); ++i) a.data()[i] = u(rng);
  return a;
}

// Mean and population variance of the rows, two-pass.
void direct_moments(const RowMatrix<double>& x, Eigen::VectorXd& mean, Eigen::VectorXd& var) {
  mean = x.colwise().mean().transpose();
  var = (x.rowwise() - mean.transpose()).array().square().colwise().mean().transpose();
}

TEST(RunningMeanStd, MergedBatchesMatchADirectComputation) {
  std::mt19937_64 rng(1);
  std::normal_distribution<double> n(3.0, 2.0);
  RunningMeanStd stats(4);
  EXPECT_EQ(stats.count(), 0);
  EXPECT_TRUE((stats.var().array() == 1).all());  // identity until data arrives
  RowMatrix<double> all(0, 4);
  for (Index rows : {1, 7, 1, 32, 3}) {
    RowMatrix<double> batch(rows, 4);
    for (Index i = 0; i < batch.size(); ++i) batch.data()[i] = n(rng) * double(1 + i % 4);
    stats.update(batch);
    RowMatrix<double> grown(all.rows() + rows, 4);
    grown << all, batch;
    all = grown;
    Eigen::VectorXd mean, var;
    direct_moments(all, mean, var);
    EXPECT_EQ(stats.count(), double(all.rows()));
    EXPECT_LT((stats.mean() - mean).cwiseAbs().maxCoeff(), 1e-12);
    EXPECT_LT((stats.var() - var).cwiseAbs().maxCoeff(), 1e-11);
  }
  stats.update(RowMatrix<double>(0, 4));  // an empty batch changes nothing
  EXPECT_EQ(stats.count(), 44.0);
  EXPECT_THROW(stats.update(RowMatrix<double>::Zero(2, 3)), ShapeError);
}

TEST(RunningMeanStd, StateSurvivesASaveAndLoad) {
  RunningMeanStd a(3), b(3);
  a.update(RowMatrix<double>::Random(10, 3));
  b.load_state(a.state());
  EXPECT_EQ(b.mean(), a.mean());
  EXPECT_EQ(b.var(), a.var());
  EXPECT_EQ(b.count(), a.count());
  const RowMatrix<double> more = RowMatrix<double>::Random(5, 3);
  a.update(more);
  b.update(more);
  EXPECT_EQ(b.mean(), a.mean());
  EXPECT_EQ(b.var(), a.var());

  RunningMeanStd::State bad = a.state();
  bad.mean.resize(2);
  EXPECT_THROW(b.load_state(bad), ShapeError);
  bad = a.state();
  bad.var[1] = -1;
  EXPECT_THROW(b.load_state(bad), ValueError);
  bad = a.state();
  bad.count = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(b.load_state(bad), ValueError);
  bad = a.state();
  bad.mean[0] = std::numeric_limits<double>::infinity();
  EXPECT_THROW(b.load_state(bad), ValueError);
}

// Expected normalised flat vector, computed here from the statistics' definition.
Eigen::VectorXd normalized(const Eigen::VectorXd& raw, const Eigen::VectorXd& mean,
                           const Eigen::VectorXd& var) {
  Eigen::VectorXd out(raw.size());
  for (Index k = 0; k < raw.size(); ++k)
    out[k] = std::clamp((raw[k] - mean[k]) / std::sqrt(var[k] + 1e-8), -10.0, 10.0);
  return out;
}

void expect_grid_matches_flat(const Morphology& m, const Observation& o) {
  RowMatrix<bool> covered = RowMatrix<bool>::Constant(m.joints, m.obs_per_joint, false);
  for (Index k = 0; k < m.flat_obs_size(); ++k) {
    const FlatObsEntry& e = m.flat_obs[std::size_t(k)];
    if (e.source == FlatObsEntry::Source::joint) {
      EXPECT_EQ(o.joints(e.joint, e.feature), o.flat[k]);
      covered(e.joint, e.feature) = true;
    } else {
      EXPECT_EQ(o.extero[e.feature], o.flat[k]);
    }
  }
  for (Index j = 0; j < m.joints; ++j)
    for (Index f = 0; f < m.obs_per_joint; ++f)
      if (!covered(j, f)) {
        EXPECT_EQ(o.joints(j, f), 0.0) << "cell " << j << "," << f;
      }
}

TEST(NormalizeObservation, StatisticsAndOutputsMatchADirectComputation) {
  const Index copies = 4;
  VectorEnv<Body> raw([](Index) { return body(6); }, copies, 1);
  VectorEnv<Body> inner([](Index) { return body(6); }, copies, 2);
  NormalizeObservation norm(inner);
  const Morphology& m = norm.morphology();
  raw.reset(11);
  norm.reset(11);
  RowMatrix<double> seen = raw.flat_observations();
  for (int t = 0; t < 15; ++t) {  // crosses two autoresets
    const RowMatrix<double> a = normalize_actions_at(t, copies, m.flat_action_size());
    raw.step(a);
    norm.step(a);
    RowMatrix<double> grown(seen.rows() + copies, seen.cols());
    grown << seen, raw.flat_observations();
    seen = grown;
    Eigen::VectorXd mean, var;
    direct_moments(seen, mean, var);
    ASSERT_EQ(norm.statistics().count(), double(seen.rows()));
    EXPECT_LT((norm.statistics().mean() - mean).cwiseAbs().maxCoeff(), 1e-12);
    EXPECT_LT((norm.statistics().var() - var).cwiseAbs().maxCoeff(), 1e-12);
    for (Index i = 0; i < copies; ++i) {
      const Eigen::VectorXd want = normalized(raw.flat_observations().row(i).transpose(),
                                              norm.statistics().mean(), norm.statistics().var());
      EXPECT_LT((norm.observation(i).flat - want).cwiseAbs().maxCoeff(), 1e-12);
      EXPECT_EQ(norm.flat_observations().row(i), norm.observation(i).flat.transpose());
      expect_grid_matches_flat(m, norm.observation(i));
      EXPECT_EQ(norm.done(i), raw.done(i));
      EXPECT_EQ(norm.reward(i), raw.reward(i));
      if (norm.done(i)) {
        const Eigen::VectorXd fin = normalized(raw.final_observation(i).flat,
                                               norm.statistics().mean(), norm.statistics().var());
        EXPECT_LT((norm.final_observation(i).flat - fin).cwiseAbs().maxCoeff(), 1e-12);
        expect_grid_matches_flat(m, norm.final_observation(i));
      }
    }
  }
}

TEST(NormalizeObservation, ClipsAtTen) {
  VectorEnv<Body> inner([](Index) { return body(6); }, 1, 1);
  NormalizeObservation norm(inner);
  const Index ns = norm.morphology().flat_obs_size();
  norm.load_state({Eigen::VectorXd::Zero(ns), Eigen::VectorXd::Constant(ns, 1e-4), 5.0});
  Observation o;
  o.resize(norm.morphology());
  o.flat.setConstant(1.0);
  o.flat[0] = -0.0005;  // inside the clip: about -0.05
  norm.normalize(o);
  EXPECT_EQ(o.flat[1], 10.0);  // 1 / sqrt(1e-4 + 1e-8) = 99.99995, clipped
  EXPECT_NEAR(o.flat[0], -0.0005 / std::sqrt(1e-4 + 1e-8), 1e-15);
  o.flat.setConstant(-1.0);
  norm.normalize(o);
  EXPECT_EQ(o.flat.minCoeff(), -10.0);
  Observation wrong;
  wrong.flat.setZero(3);
  EXPECT_THROW(norm.normalize(wrong), ShapeError);
}

TEST(NormalizeObservation, FrozenStatisticsStayAndCheckpointsRestoreThem) {
  const Index copies = 3;
  VectorEnv<Body> inner([](Index) { return body(8); }, copies, 2);
  NormalizeObservation norm(inner);
  norm.reset(4);
  for (int t = 0; t < 10; ++t) norm.step(normalize_actions_at(t, copies, norm.morphology().flat_action_size()));
  const RunningMeanStd::State saved = norm.state();

  norm.set_training(false);
  for (int t = 0; t < 5; ++t) norm.step(normalize_actions_at(t, copies, norm.morphology().flat_action_size()));
  EXPECT_EQ(norm.state().count, saved.count);
  EXPECT_EQ(norm.state().mean, saved.mean);

  // A fresh wrapper loaded from the checkpoint normalises exactly as the frozen one does.
  VectorEnv<Body> inner2([](Index) { return body(8); }, copies, 1);
  NormalizeObservation restored(inner2);
  restored.load_state(saved);
  restored.set_training(false);
  norm.reset(99);
  restored.reset(99);
  for (int t = 0; t < 5; ++t) {
    const RowMatrix<double> a = normalize_actions_at(t, copies, norm.morphology().flat_action_size());
    norm.step(a);
    restored.step(a);
    EXPECT_EQ(norm.flat_observations(), restored.flat_observations());
  }
  // Training again moves them.
  norm.set_training(true);
  norm.step(normalize_actions_at(0, copies, norm.morphology().flat_action_size()));
  EXPECT_EQ(norm.state().count, saved.count + copies);
}

// A body whose reward is always 1 and that never ends: the discounted return is known by hand.
struct UnitReward {
  Morphology m;
  Step s;
  UnitReward() {
    m.name = "unit";
    m.joints = 1;
    m.obs_per_joint = 1;
    m.act_per_joint = 1;
    m.obs_mask.setConstant(1, 1, true);
    m.act_mask.setConstant(1, 1, true);
    m.parent = {-1};
    m.joint_names = {"j"};
    m.flat_action = {{0, 0}};
    m.flat_obs = {{FlatObsEntry::Source::joint, 0, 0}};
    m.action_low = Eigen::VectorXd::Constant(1, -1);
    m.action_high = Eigen::VectorXd::Constant(1, 1);
    s.observation.resize(m);
    s.reward = 1;
  }
  const Morphology& morphology() const { return m; }
  const Observation& reset(std::uint64_t) { return s.observation; }
  const Step& step(std::span<const double> a) {
    check_action(m, a);
    return s;
  }
};

TEST(ScaleReward, MatchesAHandComputation) {
  // One copy, r = 1, gamma 0.5: R = 1, 1.5, 1.75. The variance of the R seen so far is
  // 0, then 0.0625, then ((5/12)^2 + (1/12)^2 + (4/12)^2) / 3 = 42/432 = 0.097222...
  VectorEnv<UnitReward> inner([](Index) { return UnitReward{}; }, 1, 1);
  ScaleReward scaled(inner, 0.5);
  scaled.reset(0);
  const RowMatrix<double> a = RowMatrix<double>::Zero(1, 1);
  scaled.step(a);
  EXPECT_EQ(scaled.reward(0), 10.0);  // 1 / sqrt(0 + 1e-8) = 1e4, clipped to 10
  scaled.step(a);
  EXPECT_NEAR(scaled.reward(0), 1 / std::sqrt(0.0625 + 1e-8), 1e-12);
  scaled.step(a);
  EXPECT_NEAR(scaled.reward(0), 1 / std::sqrt(42.0 / 432.0 + 1e-8), 1e-12);
  EXPECT_NEAR(scaled.discounted_returns()(0, 0), 1.75, 1e-15);
  EXPECT_EQ(scaled.rewards()[0], scaled.reward(0));
  EXPECT_EQ(scaled.statistics().count(), 3.0);
  EXPECT_THROW(ScaleReward(inner, 1.5), ValueError);
}

TEST(ScaleReward, MatchesADirectComputationAcrossEpisodeEnds) {
  const Index copies = 3, limit = 4;
  const double gamma = 0.9;
  VectorEnv<Body> raw([](Index) { return body(limit); }, copies, 1);
  VectorEnv<Body> inner([](Index) { return body(limit); }, copies, 2);
  ScaleReward scaled(inner, gamma);
  raw.reset(21);
  scaled.reset(21);
  std::vector<double> returns(copies, 0.0), seen;
  Index ends = 0;
  for (int t = 0; t < 11; ++t) {
    const RowMatrix<double> a = normalize_actions_at(t, copies, scaled.morphology().flat_action_size());
    raw.step(a);
    scaled.step(a);
    for (Index i = 0; i < copies; ++i) {
      returns[std::size_t(i)] = gamma * returns[std::size_t(i)] + raw.reward(i);
      seen.push_back(returns[std::size_t(i)]);
    }
    double mean = 0, var = 0;
    for (double r : seen) mean += r;
    mean /= double(seen.size());
    for (double r : seen) var += (r - mean) * (r - mean);
    var /= double(seen.size());
    for (Index i = 0; i < copies; ++i) {
      const double want = std::clamp(raw.reward(i) / std::sqrt(var + 1e-8), -10.0, 10.0);
      EXPECT_NEAR(scaled.reward(i), want, 1e-12) << "step " << t << " copy " << i;
      EXPECT_EQ(scaled.episode(i).length, raw.episode(i).length);  // raw statistics kept
      if (raw.done(i)) returns[std::size_t(i)] = 0, ++ends;
      EXPECT_DOUBLE_EQ(scaled.discounted_returns()(i, 0), returns[std::size_t(i)]);
    }
  }
  EXPECT_EQ(ends, 2 * copies);  // 11 steps with limit 4: the zeroing was exercised twice
}

TEST(ScaleReward, StateRestoresAndFreezes) {
  VectorEnv<UnitReward> inner([](Index) { return UnitReward{}; }, 2, 1);
  ScaleReward scaled(inner, 0.99);
  scaled.reset(0);
  const RowMatrix<double> a = RowMatrix<double>::Zero(2, 1);
  for (int t = 0; t < 5; ++t) scaled.step(a);
  const RunningMeanStd::State saved = scaled.state();
  scaled.set_training(false);
  scaled.step(a);
  EXPECT_EQ(scaled.state().count, saved.count);

  VectorEnv<UnitReward> inner2([](Index) { return UnitReward{}; }, 2, 1);
  ScaleReward restored(inner2, 0.99);
  restored.load_state(saved);
  restored.set_training(false);
  restored.reset(0);
  restored.step(a);
  EXPECT_EQ(restored.reward(0), 1 / std::sqrt(saved.var[0] + 1e-8));
  EXPECT_EQ(restored.reward(0), scaled.reward(0));
}

TEST(VectorWrappers, StackAndSatisfyTheConcept) {
  static_assert(VectorEnvironment<VectorEnv<Body>>);
  static_assert(VectorEnvironment<NormalizeObservation<VectorEnv<Body>>>);
  static_assert(VectorEnvironment<ScaleReward<NormalizeObservation<VectorEnv<Body>>>>);
  VectorEnv<Body> inner([](Index) { return body(5); }, 2, 2);
  NormalizeObservation norm(inner);
  ScaleReward both(norm, 0.99);
  both.reset(1);
  both.step(normalize_actions_at(0, 2, both.morphology().flat_action_size()));
  EXPECT_EQ(both.flat_observations(), norm.flat_observations());
  EXPECT_EQ(norm.statistics().count(), 4.0);  // reset and one step, two copies each
  EXPECT_EQ(both.statistics().count(), 2.0);
}

TEST(VectorWrappers, SteadyStateStepAllocatesNothing) {
  VectorEnv<Body> inner([](Index) { return body(5); }, 4, 2);
  NormalizeObservation norm(inner);
  ScaleReward both(norm, 0.99);
  both.reset(2);
  const RowMatrix<double> a = normalize_actions_at(0, 4, both.morphology().flat_action_size());
  for (int t = 0; t < 12; ++t) both.step(a);
  long steady = 0, copying = 0;
  {
    test::AllocationWindow window;
    for (int t = 0; t < 30; ++t) both.step(a);  // six episode ends per copy
    steady = window.count();
  }
  RunningMeanStd::State fresh;
  {
    test::AllocationWindow window;
    fresh = both.state();  // copies two Eigen vectors: the counter must see them
    copying = window.count();
  }
  EXPECT_EQ(steady, 0);
  EXPECT_GE(copying, ODM_TEST_COUNTS_MALLOC ? 1 : 0);
  EXPECT_EQ(fresh.count, both.statistics().count());
}

}  // namespace
}  // namespace odm::env
