// VectorEnv: determinism across thread counts, the autoreset rule, errors carried out of the
// workers with the copy index, and a steady-state step that allocates nothing.
#include "support/allocation_counter.hpp"  // first: replaces the allocators

#include <gtest/gtest.h>

#include "support/error_of.hpp"

#include <atomic>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <stdexcept>
#include <string>
#include <new>
#include <random>
#include <vector>

#include "odm/env/clip_action.hpp"
#include "odm/env/planar_reacher.hpp"
#include "odm/env/record_episode_statistics.hpp"
#include "odm/env/time_limit.hpp"
#include "odm/env/vector_env.hpp"


namespace odm::env {
namespace {

using Reacher = TimeLimit<PlanarReacher>;

Reacher make_reacher(Index links, Index limit, double success_radius = 0) {
  PlanarReacherConfig c;
  c.links = links;
  c.success_radius = success_radius;
  return Reacher(PlanarReacher(c), limit);
}

// Deterministic pseudo-random actions for step t (a function of t only).
RowMatrix<double> actions_at(int t, Index copies, Index na) {
  std::mt19937_64 rng(1000 + std::uint64_t(t));
  std::uniform_real_distribution<double> u(-1, 1);
  RowMatrix<double> a(copies, na);
  for (Index i = 0; i < a.size(); ++i) a.data()[i] = u(rng);
  return a;
}

struct Trace {
  std::vector<double> values;  // flat observations, rewards, flags, final observations
  bool operator==(const Trace& o) const {
    return values.size() == o.values.size() &&
           std::memcmp(values.data(), o.values.data(), values.size() * sizeof(double)) == 0;
  }
};

Trace run(Index copies, int threads, std::uint64_t seed, int steps) {
  VectorEnv<Reacher> v([](Index) { return make_reacher(3, 7); }, copies, threads);
  v.reset(seed);
  Trace tr;
  const auto& f0 = v.flat_observations();
  tr.values.insert(tr.values.end(), f0.data(), f0.data() + f0.size());
  for (int t = 0; t < steps; ++t) {
    v.step(actions_at(t, copies, v.morphology().flat_action_size()));
    const auto& f = v.flat_observations();
    tr.values.insert(tr.values.end(), f.data(), f.data() + f.size());
    for (Index i = 0; i < copies; ++i) {
      tr.values.push_back(v.reward(i));
      tr.values.push_back(double(v.terminated(i)) + 2 * double(v.truncated(i)));
      if (v.done(i)) {
        const auto& fo = v.final_observation(i).flat;
        tr.values.insert(tr.values.end(), fo.data(), fo.data() + fo.size());
        tr.values.push_back(v.episode(i).episode_return);
        tr.values.push_back(double(v.episode(i).length));
      }
    }
  }
  return tr;
}

TEST(VectorEnv, SameSeedGivesBitIdenticalRunsForAnyThreadCount) {
  const Trace one = run(5, 1, 42, 30);
  EXPECT_TRUE(one == run(5, 1, 42, 30));
  EXPECT_TRUE(one == run(5, 2, 42, 30));
  EXPECT_TRUE(one == run(5, 8, 42, 30));  // more threads than copies
  EXPECT_FALSE(one == run(5, 2, 43, 30));
}

TEST(VectorEnv, CopyIIsResetWithSeedPlusI) {
  VectorEnv<Reacher> v([](Index) { return make_reacher(2, 50); }, 3, 2);
  v.reset(100);
  for (Index i = 0; i < 3; ++i) {
    Reacher single = make_reacher(2, 50);
    const Observation& o = single.reset(100 + std::uint64_t(i));
    EXPECT_EQ(o.flat, v.observation(i).flat) << "copy " << i;
    EXPECT_EQ(o.flat.transpose(), v.flat_observations().row(i));
  }
  EXPECT_NE(v.observation(0).flat, v.observation(1).flat);
}

TEST(VectorEnv, AutoresetKeepsTheFinalObservationOfATruncatedEpisode) {
  const Index limit = 4;
  VectorEnv<Reacher> v([&](Index) { return make_reacher(2, limit); }, 2, 2);
  Reacher shadow = make_reacher(2, limit);  // replays copy 1 by hand
  v.reset(7);
  shadow.reset(8);
  const RowMatrix<double> a = RowMatrix<double>::Constant(2, 2, 0.3);
  const std::vector<double> a1{0.3, 0.3};
  Eigen::VectorXd last;
  double total = 0;
  for (Index t = 1; t <= limit; ++t) {
    v.step(a);
    const Step& s = shadow.step(a1);
    last = s.observation.flat;
    total += s.reward;
    EXPECT_EQ(v.reward(1), s.reward);
    EXPECT_FALSE(v.terminated(1));
    EXPECT_EQ(v.truncated(1), t == limit) << "step " << t;
    EXPECT_EQ(v.done(1), t == limit) << "step " << t;
    if (t < limit) {
      EXPECT_EQ(v.observation(1).flat, s.observation.flat);
    }
  }
  ASSERT_TRUE(v.done(1));
  EXPECT_EQ(v.final_observation(1).flat, last);
  EXPECT_EQ(v.episode(1).length, limit);
  EXPECT_DOUBLE_EQ(v.episode(1).episode_return, total);
  // The new episode started from the first seed of copy 1's stream (seeded with 7 + 1).
  std::mt19937_64 stream(8);
  Reacher fresh = make_reacher(2, limit);
  EXPECT_EQ(v.observation(1).flat, fresh.reset(stream()).flat);
  EXPECT_EQ(v.flat_observations().row(1), v.observation(1).flat.transpose());
  EXPECT_NE(v.observation(1).flat, last);
  // And it runs on: the next step is the new episode's first, not done.
  v.step(a);
  EXPECT_FALSE(v.done(1));
}

TEST(VectorEnv, TerminationIsReportedAsTerminatedNotTruncated) {
  // A success radius larger than the workspace ends every episode at its first step.
  VectorEnv<Reacher> v([](Index) { return make_reacher(2, 50, 1.0); }, 3, 2);
  v.reset(1);
  v.step(RowMatrix<double>::Zero(3, 2));
  for (Index i = 0; i < 3; ++i) {
    EXPECT_TRUE(v.terminated(i));
    EXPECT_FALSE(v.truncated(i));
    EXPECT_FALSE(v.diverged(i));
    EXPECT_EQ(v.episode(i).length, 1);
    EXPECT_DOUBLE_EQ(v.episode(i).episode_return, v.reward(i));
    EXPECT_DOUBLE_EQ(v.rewards()[i], v.reward(i));
  }
}

TEST(VectorEnv, EpisodeStatisticsFromTheEnvironmentAreKept) {
  // RecordEpisodeStatistics fills EpisodeEnd itself; VectorEnv passes it through unchanged.
  using Recorded = RecordEpisodeStatistics<Reacher>;
  VectorEnv<Recorded> v([](Index) { return Recorded(make_reacher(2, 3)); }, 2, 1);
  v.reset(3);
  double ret = 0;
  for (int t = 0; t < 3; ++t) {
    v.step(RowMatrix<double>::Constant(2, 2, -0.5));
    ret += v.reward(0);
  }
  ASSERT_TRUE(v.done(0));
  EXPECT_EQ(v.episode(0).length, 3);
  EXPECT_DOUBLE_EQ(v.episode(0).episode_return, ret);
}

TEST(VectorEnv, BadActionsAreRefusedWithTheCopyIndex) {
  VectorEnv<Reacher> v([](Index) { return make_reacher(2, 50); }, 5, 2);
  EXPECT_THROW(v.step(RowMatrix<double>::Zero(5, 2)), UsageError);  // before reset
  EXPECT_THROW((void)v.observation(0), UsageError);
  v.reset(0);
  EXPECT_THROW(v.step(RowMatrix<double>::Zero(4, 2)), ShapeError);
  EXPECT_THROW(v.step(RowMatrix<double>::Zero(5, 3)), ShapeError);
  EXPECT_NE(test::error_of([&] { v.step(RowMatrix<double>::Zero(5, 3)); }).find("expected copies x n_a = 5x2"),
            std::string::npos);

  RowMatrix<double> a = RowMatrix<double>::Zero(5, 2);
  a(3, 1) = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(v.step(a), ValueError);
  v.reset(0);
  const std::string nan_msg = test::error_of([&] { v.step(a); });
  EXPECT_NE(nan_msg.find("VectorEnv copy 3 of 5"), std::string::npos) << nan_msg;
  EXPECT_NE(nan_msg.find("action[1]"), std::string::npos) << nan_msg;
  // After a failed step the copies are in an unknown state: stepping again needs a reset.
  const std::string again = test::error_of([&] { v.step(RowMatrix<double>::Zero(5, 2)); });
  EXPECT_NE(again.find("call reset()"), std::string::npos) << again;

  v.reset(0);
  a(3, 1) = 0;
  a(0, 0) = -std::numeric_limits<double>::infinity();
  a(4, 0) = std::numeric_limits<double>::infinity();  // the lowest copy is reported
  const std::string inf_msg = test::error_of([&] { v.step(a); });
  EXPECT_NE(inf_msg.find("VectorEnv copy 0 of 5"), std::string::npos) << inf_msg;
  EXPECT_NE(inf_msg.find("inf"), std::string::npos) << inf_msg;
  v.reset(0);
  v.step(RowMatrix<double>::Zero(5, 2));  // usable again after reset
  EXPECT_THROW((void)v.observation(5), ValueError);
}

// An environment whose step throws something that is not an odm error.
struct Exploding {
  PlanarReacher body;
  int fuse = 2;
  const Morphology& morphology() const { return body.morphology(); }
  const Observation& reset(std::uint64_t seed) { return body.reset(seed); }
  const Step& step(std::span<const double> a) {
    if (--fuse == 0) throw std::runtime_error("simulator blew up");
    return body.step(a);
  }
};

TEST(VectorEnv, ForeignExceptionsCarryTheCopyIndex) {
  VectorEnv<Exploding> v([](Index i) { return Exploding{PlanarReacher{}, i == 2 ? 1 : 100}; }, 4,
                         2);
  v.reset(0);
  const std::string msg = test::error_of([&] { v.step(RowMatrix<double>::Zero(4, 2)); });
  EXPECT_NE(msg.find("VectorEnv copy 2 of 4: simulator blew up"), std::string::npos) << msg;
}

// An environment whose observations do not have its morphology's sizes.
struct Misshapen {
  PlanarReacher body;
  Observation wrong;
  const Morphology& morphology() const { return body.morphology(); }
  const Observation& reset(std::uint64_t) {
    wrong.joints.setZero(2, 3);
    wrong.extero.setZero(5);
    wrong.flat.setZero(7);  // should be 11
    return wrong;
  }
  const Step& step(std::span<const double> a) { return body.step(a); }
};

TEST(VectorEnv, MisshapenObservationsAreRefusedNotCopied) {
  VectorEnv<Misshapen> v([](Index) { return Misshapen{}; }, 2, 2);
  const std::string msg = test::error_of([&] { v.reset(0); });
  EXPECT_NE(msg.find("VectorEnv copy 0 of 2: odm::env: observation of body 'planar_reacher2' has "
                     "grid 2x3, extero 5, flat 7; its morphology says 2x3, 5, 11"),
            std::string::npos)
      << msg;
  EXPECT_THROW(v.step(RowMatrix<double>::Zero(2, 2)), UsageError);
}

TEST(VectorEnv, RefusesMixedBodiesAndBadSizes) {
  auto mixed = [] {
    VectorEnv<Reacher> v([](Index i) { return make_reacher(i == 0 ? 2 : 3, 50); }, 2, 1);
  };
  EXPECT_THROW(mixed(), ValueError);
  EXPECT_NE(test::error_of(mixed).find("copy 1 has body 'planar_reacher3'"), std::string::npos)
      << test::error_of(mixed);
  EXPECT_THROW(VectorEnv<Reacher>([](Index) { return make_reacher(2, 5); }, 0, 1), ValueError);
  EXPECT_THROW(VectorEnv<Reacher>([](Index) { return make_reacher(2, 5); }, 2, 0), ValueError);
}

TEST(VectorEnv, SteadyStateStepAllocatesNothing) {
  using Clipped = ClipAction<Reacher>;
  VectorEnv<Clipped> v([](Index) { return Clipped(make_reacher(4, 5)); }, 6, 2);
  v.reset(9);
  const RowMatrix<double> a = actions_at(0, 6, 4) * 3.0;  // also exercises clipping
  for (int t = 0; t < 12; ++t) v.step(a);  // warm-up, including autoresets
  long steady = 0, seen = 0;
  {
    test::AllocationWindow window;
    for (int t = 0; t < 40; ++t) v.step(a);  // 8 episode ends per copy
    steady = window.count();
  }
  {
    test::AllocationWindow window;  // the counter sees allocations at all, Eigen's included
    std::vector<double>* p = new std::vector<double>(3);
    delete p;
    Eigen::VectorXd x(100);
    x.setZero();
    seen = window.count();
  }
  EXPECT_EQ(steady, 0);
  EXPECT_GE(seen, ODM_TEST_COUNTS_MALLOC ? 3 : 2);
}

}  // namespace
}  // namespace odm::env
