// Snapshots (odm/env/snapshot.hpp) of the pure C++ body through the whole vector stack the
// trainer uses (TimeLimit, VectorEnv, NormalizeObservation, ScaleReward): a stack restored into a
// freshly built one continues bit for bit, episodes ending and autoresetting on the way; a
// snapshot of another layout is refused by name.
#include <gtest/gtest.h>

#include "support/error_of.hpp"

#include <cstring>
#include <random>
#include <string>
#include <vector>

#include "odm/env/clip_action.hpp"
#include "odm/env/normalize_observation.hpp"
#include "odm/env/planar_reacher.hpp"
#include "odm/env/record_episode_statistics.hpp"
#include "odm/env/scale_reward.hpp"
#include "odm/env/snapshot.hpp"
#include "odm/env/time_limit.hpp"
#include "odm/env/vector_env.hpp"

namespace odm::env {
namespace {

using Body = RecordEpisodeStatistics<TimeLimit<PlanarReacher>>;
static_assert(Snapshottable<Body>);
static_assert(Snapshottable<ClipAction<Body>>);  // every wrapper passes snapshots through

struct Stack {
  Stack(Index copies, int threads, Index links = 3)
      : raw([links](Index) {
              PlanarReacherConfig c;
              c.links = links;
              c.passive_wrist = true;
              return Body(TimeLimit<PlanarReacher>(PlanarReacher(c), 37));
            },
            copies, threads),
        obs(raw),
        reward(obs, 0.99) {}
  VectorEnv<Body> raw;
  NormalizeObservation<VectorEnv<Body>> obs;
  ScaleReward<NormalizeObservation<VectorEnv<Body>>> reward;
};
static_assert(SnapshottableVector<ScaleReward<NormalizeObservation<VectorEnv<Body>>>>);

RowMatrix<double> actions_at(int t, Index copies, Index na) {
  std::mt19937_64 rng(900 + std::uint64_t(t));
  std::uniform_real_distribution<double> u(-1.5, 1.5);  // some outside the bounds
  RowMatrix<double> a(copies, na);
  for (Index i = 0; i < a.size(); ++i) a.data()[i] = u(rng);
  return a;
}

// What the next `steps` steps give: observations, rewards, ends, episode returns.
std::vector<double> trace(Stack& s, int from, int steps) {
  std::vector<double> out;
  const Index n = s.reward.size(), na = s.reward.morphology().flat_action_size();
  for (int t = from; t < from + steps; ++t) {
    s.reward.step(actions_at(t, n, na));
    const auto& f = s.reward.flat_observations();
    out.insert(out.end(), f.data(), f.data() + f.size());
    for (Index i = 0; i < n; ++i) {
      out.push_back(s.reward.reward(i));
      out.push_back(s.reward.done(i));
      if (s.reward.done(i)) {
        out.push_back(s.reward.episode(i).episode_return);
        const auto& fin = s.reward.final_observation(i).flat;
        out.insert(out.end(), fin.data(), fin.data() + fin.size());
      }
    }
  }
  return out;
}

bool bit_equal(const std::vector<double>& a, const std::vector<double>& b) {
  return a.size() == b.size() && std::memcmp(a.data(), b.data(), a.size() * sizeof(double)) == 0;
}

TEST(EnvSnapshot, RestoredStackContinuesBitForBit) {
  for (int threads : {1, 2}) {
    SCOPED_TRACE(threads);
    Stack a(5, threads);
    a.reward.reset(11);
    trace(a, 0, 50);  // past the 37-step limit: every copy has autoreset once
    io::StateWriter w;
    a.reward.save_snapshot(w);
    const std::vector<double> want = trace(a, 50, 90);

    Stack b(5, 3 - threads);  // another thread count: snapshots do not depend on it
    b.reward.reset(999);      // a different state first, to be overwritten
    trace(b, 0, 3);
    io::StateReader r = io::StateReader::from_text(w.text(), "test");
    b.reward.load_snapshot(r);
    r.finish();
    const std::vector<double> got = trace(b, 50, 90);
    EXPECT_TRUE(bit_equal(got, want));
    EXPECT_EQ(b.obs.statistics().count(), a.obs.statistics().count());
  }
}

TEST(EnvSnapshot, SnapshotRightAfterResetRestores) {
  Stack a(3, 1);
  a.reward.reset(4);
  io::StateWriter w;
  a.reward.save_snapshot(w);
  const std::vector<double> want = trace(a, 0, 45);
  Stack b(3, 1);
  io::StateReader r(w.data(), "test");
  b.reward.load_snapshot(r);  // never reset: the snapshot is enough
  EXPECT_TRUE(bit_equal(trace(b, 0, 45), want));
}

std::string error_of(Stack& s, const io::StateWriter& w) {
  return test::error_of<ValueError>([&] {
    io::StateReader r(w.data(), "snapshot");
    s.reward.load_snapshot(r);
    r.finish();
  });
}

TEST(EnvSnapshot, AnotherLayoutIsRefusedByName) {
  Stack a(4, 1);
  a.reward.reset(1);
  io::StateWriter w;
  a.reward.save_snapshot(w);
  Stack fewer(3, 1);
  EXPECT_EQ(error_of(fewer, w), "snapshot: saved with 4 environment copies, this run has 3");
  Stack longer_arm(4, 1, 5);
  EXPECT_EQ(error_of(longer_arm, w),
            "snapshot: a snapshot of body 'planar_reacher3_passive_wrist', this one is "
            "'planar_reacher5_passive_wrist'");
}

TEST(EnvSnapshot, NeedsARunningEnvironment) {
  Stack a(2, 1);
  io::StateWriter w;
  EXPECT_THROW(a.reward.save_snapshot(w), UsageError);  // never reset
}

}  // namespace
}  // namespace odm::env
