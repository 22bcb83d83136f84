// The ragdoll walker (odm_mujoco/ragdoll_task.hpp, bodies/ragdoll.xml): the paper's table row,
// the reward against a hand computation, the target moving on, seeded pushes and trajectories
// bit for bit, snapshots resuming mid-push, 1000 random steps without divergence, bad input.
#include <gtest/gtest.h>

#include "support/error_of.hpp"

#include <cmath>
#include <cstring>
#include <random>
#include <vector>

#include "odm/env/vector_env.hpp"
#include "odm_mujoco/bodies.hpp"

namespace odm::mujoco {
namespace ragdoll_test {

MujocoEnv ragdoll(RagdollSettings s = {}) {
  return MujocoEnv(load_model(gym_body_file("ragdoll")), std::make_unique<RagdollTask>(s));
}
RagdollTask& task_of(MujocoEnv& env) { return static_cast<RagdollTask&>(env.task()); }

// Uniform random actions from a seeded stream; every episode restarts with the next seed.
struct Rollout {
  std::vector<double> trace;  // observations, rewards, flags, pushes
  int pushes = 0, episodes = 0, diverged = 0, non_finite = 0;
};
// bang_bang: every action -1 or +1 (the stiffest PD torques), else uniform in [-1, 1].
Rollout rollout(MujocoEnv& env, std::uint64_t seed, int steps, bool bang_bang = false) {
  Rollout out;
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::vector<double> a(std::size_t(env.morphology().flat_action_size()));
  env.reset(seed);
  for (int t = 0; t < steps; ++t) {
    for (double& v : a) v = bang_bang ? (u(rng) < 0 ? -1.0 : 1.0) : u(rng);
    const env::Step& s = env.step(a);
    const auto push = task_of(env).push();
    out.pushes += push[0] != 0 || push[1] != 0;
    out.trace.insert(out.trace.end(), s.observation.flat.data(),
                     s.observation.flat.data() + s.observation.flat.size());
    out.trace.insert(out.trace.end(), {s.reward, double(s.terminated), push[0], push[1]});
    for (Index i = 0; i < s.observation.flat.size(); ++i) out.non_finite += !std::isfinite(s.observation.flat[i]);
    out.diverged += s.diverged;
    if (s.done()) ++out.episodes, env.reset(seed + 1000 + std::uint64_t(t));
  }
  return out;
}
bool same_bits(const std::vector<double>& a, const std::vector<double>& b) {
  return a.size() == b.size() && std::memcmp(a.data(), b.data(), a.size() * sizeof(double)) == 0;
}

TEST(Ragdoll, MorphologyIsThePapersRow) {
  MujocoEnv env = ragdoll();
  const env::Morphology& m = env.morphology();
  EXPECT_EQ(m.joints, 16);
  EXPECT_EQ(m.obs_per_joint, 15);
  EXPECT_EQ(m.act_per_joint, 4);
  EXPECT_EQ(m.extero, 18);
  EXPECT_EQ(m.flat_obs_size(), 243);
  EXPECT_EQ(m.flat_action_size(), 39);
  EXPECT_EQ(m.act_mask.size() - m.act_mask.count(), 25);
  // The paper's 45 masked observation cells do not fit its own 243 (16 x 15 - 45 + 18 = 213):
  // ML-Agents' Walker masks 5 features of 3 parts (hips, hands), 15 cells (docs/design/0072).
  EXPECT_EQ(m.obs_mask.size() - m.obs_mask.count(), 15);
  EXPECT_EQ(m.joints * m.obs_per_joint - (m.obs_mask.size() - m.obs_mask.count()) + m.extero,
            m.flat_obs_size());
  EXPECT_EQ(m.joint_names.front(), "hips");
  EXPECT_EQ(m.parent[2], 0);  // spine on the hips
  EXPECT_EQ(m.parent[1], 2);  // chest on the spine
}

TEST(Ragdoll, ResetObservationAndStrength) {
  MujocoEnv env = ragdoll();
  const env::Observation& o = env.reset(5);
  for (int k = 0; k < 16; ++k) {
    if (!env.morphology().obs_mask(k, 10)) continue;
    EXPECT_NEAR(o.joints(k, 10), 1.0, 1e-9) << "limb " << k << " starts at its rest rotation";
    EXPECT_EQ(o.joints(k, 14), 0.5);
  }
  EXPECT_EQ(o.joints(0, 7), 0.0);  // the hips relative to themselves
  // The target lies 3-10 m away, in the walking frame straight ahead.
  EXPECT_GT(o.extero[15], 3.0 - 1e-9);
  EXPECT_LT(o.extero[15], 10.0 + 1e-9);
  EXPECT_NEAR(o.extero[16], 0.0, 1e-9);
  std::vector<double> a(39, 0.0);
  a[26 + 3] = 0.6;  // the 4th strength: thighL's
  const env::Step& s = env.step(a);
  EXPECT_DOUBLE_EQ(s.observation.joints(4, 14), 0.8);
  EXPECT_DOUBLE_EQ(s.observation.joints(1, 14), 0.5);
}

// The reward by hand: the whole body sliding at 4 m/s toward the target, facing it:
// (1 - ((10 - 4) / 10)^2)^2 * (1 + 1) / 2 = 0.4096; at 10 m/s the first factor is 1; facing
// away the second is (cos(pi) + 1) / 2 = 0, facing sideways (cos(pi/2) + 1) / 2 = 0.5.
TEST(Ragdoll, RewardMatchesHandComputation) {
  MujocoEnv env = ragdoll();
  env.reset(9);
  RagdollTask& task = task_of(env);
  const mjModel* m = env.model();
  mjData* d = env.data();
  const auto target = task.target();
  const double dx = target[0] - d->qpos[0], dy = target[1] - d->qpos[1];
  const double yaw = std::atan2(dy, dx), n = std::hypot(dx, dy);
  auto set = [&](double heading, double speed) {
    d->qpos[3] = std::cos(heading / 2), d->qpos[4] = d->qpos[5] = 0, d->qpos[6] = std::sin(heading / 2);
    for (int i = 0; i < m->nv; ++i) d->qvel[i] = 0;
    d->qvel[0] = speed * dx / n, d->qvel[1] = speed * dy / n;
    mj_forward(m, d);
  };
  const std::vector<double> a(39, 0.0);
  set(yaw, 4.0);
  EXPECT_NEAR(task.reward(m, d, a), 0.4096, 1e-9);
  set(yaw, 10.0);
  EXPECT_NEAR(task.reward(m, d, a), 1.0, 1e-9);
  set(yaw + std::numbers::pi, 4.0);
  EXPECT_NEAR(task.reward(m, d, a), 0.0, 1e-9);
  set(yaw + std::numbers::pi / 2, 4.0);
  EXPECT_NEAR(task.reward(m, d, a), 0.4096 * 0.5, 1e-9);
}

TEST(Ragdoll, TargetMovesOnWhenReached) {
  MujocoEnv env = ragdoll();
  env.reset(2);
  RagdollTask& task = task_of(env);
  const auto before = task.target();
  mjData* d = env.data();
  d->qpos[0] = before[0] + 0.5, d->qpos[1] = before[1];  // within reach
  mj_forward(env.model(), d);
  env.step(std::vector<double>(39, 0.0));
  const auto after = task.target();
  EXPECT_NE(after, before);
  const double r = std::hypot(after[0] - (before[0] + 0.5), after[1] - before[1]);
  EXPECT_GE(r, 3.0 - 0.05);  // from the hips where the step began (they moved a little)
  EXPECT_LE(r, 10.0 + 0.05);
}

TEST(Ragdoll, SameSeedSamePushesAndTrajectoryBitForBit) {
  MujocoEnv a = ragdoll(), b = ragdoll();
  const Rollout ra = rollout(a, 11, 400), rb = rollout(b, 11, 400);
  EXPECT_TRUE(same_bits(ra.trace, rb.trace));
  EXPECT_GT(ra.pushes, 0) << "400 steps at push_rate 0.05 x 3 steps should push";
  EXPECT_GT(ra.episodes, 0);
  MujocoEnv c = ragdoll();
  EXPECT_FALSE(same_bits(rollout(c, 12, 400).trace, ra.trace));
  // The pushes change what happens: the same seed without them differs.
  MujocoEnv quiet = ragdoll({.push_rate = 0});
  const Rollout rq = rollout(quiet, 11, 400);
  EXPECT_EQ(rq.pushes, 0);
  EXPECT_FALSE(same_bits(rq.trace, ra.trace));
}

// VectorEnv copies (auto-resetting) follow the same trajectories on 1 and 2 threads.
TEST(Ragdoll, OneAndTwoThreadsAgreeBitForBit) {
  auto make = [](Index) { return ragdoll(); };
  env::VectorEnv<MujocoEnv> one(make, 4, 1), two(make, 4, 2);
  RowMatrix<double> act(4, 39);
  auto go = [&](env::VectorEnv<MujocoEnv>& v) {
    std::vector<double> out;
    v.reset(8);
    for (int t = 0; t < 120; ++t) {
      for (Index i = 0; i < act.size(); ++i) act.data()[i] = std::sin(0.3 * t + 0.7 * double(i));
      v.step(act);
      out.insert(out.end(), v.flat_observations().data(),
                 v.flat_observations().data() + v.flat_observations().size());
      out.insert(out.end(), v.rewards().data(), v.rewards().data() + v.rewards().size());
    }
    return out;
  };
  EXPECT_TRUE(same_bits(go(one), go(two)));
}

TEST(Ragdoll, SnapshotMidPushResumesBitEqual) {
  MujocoEnv a = ragdoll({.push_rate = 0.5}), b = ragdoll({.push_rate = 0.5});
  std::vector<double> act(39, 0.1);
  a.reset(4);
  int t = 0;
  while (task_of(a).push()[0] == 0 && t < 50) a.step(act), ++t;  // until a push is running
  ASSERT_NE(task_of(a).push()[0], 0.0);
  io::StateWriter w;
  a.save_snapshot(w);
  std::vector<double> ta, tb;
  auto go = [&](MujocoEnv& e, std::vector<double>& out) {
    std::mt19937_64 rng(7);
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    for (int i = 0; i < 80; ++i) {
      for (double& v : act) v = u(rng);
      const env::Step& s = e.step(act);
      out.insert(out.end(), s.observation.flat.data(), s.observation.flat.data() + s.observation.flat.size());
      out.insert(out.end(), {s.reward, task_of(e).push()[0], task_of(e).target()[0]});
      if (s.done()) e.reset(std::uint64_t(i));
    }
  };
  b.reset(123);
  b.step(act);
  io::StateReader r(w.data(), "snapshot");
  b.load_snapshot(r);
  r.finish();
  go(b, tb);
  go(a, ta);  // a goes on from where it was saved
  EXPECT_TRUE(same_bits(ta, tb));
}

TEST(Ragdoll, ThousandRandomStepsDoNotDiverge) {
  MujocoEnv env = ragdoll();
  for (bool bang_bang : {false, true}) {
    const Rollout r = rollout(env, 21, 1000, bang_bang);
    EXPECT_EQ(r.diverged, 0) << "bang_bang " << bang_bang;
    EXPECT_EQ(r.non_finite, 0) << "bang_bang " << bang_bang;
    EXPECT_GT(r.episodes, 0);
  }
}

TEST(Ragdoll, BadInputIsNamed) {
  MujocoEnv env = ragdoll();
  env.reset(1);
  EXPECT_NE(test::error_of([&] { env.step(std::vector<double>(26, 0.0)); }).find("39"), std::string::npos);
  env.reset(1);
  std::vector<double> a(39, 0.0);
  a[30] = std::nan("");
  EXPECT_NE(test::error_of([&] { env.step(a); }).find("action[30] of body 'ragdoll' is nan"), std::string::npos);
  env.reset(1);
  a[30] = 1.5;  // beyond the range: clipped, as MuJoCo clips ctrl (strength 30 - 26 = 4: shinL)
  EXPECT_DOUBLE_EQ(env.step(a).observation.joints(5, 14), 1.0);
  // The ragdoll's task on another body names what is missing.
  EXPECT_NE(test::error_of([] {
              MujocoEnv(load_model(gym_body_file("hopper")), std::make_unique<RagdollTask>());
            }).find("ragdoll: model needs a free root joint"),
            std::string::npos);
  EXPECT_NE(test::error_of([] {
              MujocoEnv(load_model(gym_body_file("humanoid")), std::make_unique<RagdollTask>());
            }).find("no body 'hips'"),
            std::string::npos);
  // A snapshot whose strengths are out of range, or whose push is too strong, is refused by field.
  auto load = [&](double strength, double push) {
    io::StateWriter w;
    w.engine("ragdoll.noise", std::mt19937_64(1));
    const std::vector<double> target = {1, 2}, strengths(16, strength), force = {push, 0};
    w.f64s("ragdoll.target", target);
    w.f64s("ragdoll.strength", strengths);
    w.u64("ragdoll.push_left", 2);
    w.f64s("ragdoll.push", force);
    io::StateReader r(w.data(), "snap");
    return test::error_of<ValueError>([&] { task_of(env).load_state(r); });
  };
  EXPECT_EQ(load(0.3, 100), test::kNoError);
  EXPECT_NE(load(1.5, 100).find("field 'ragdoll.strength' holds 1.5"), std::string::npos);
  EXPECT_NE(load(0.3, 900).find("field 'ragdoll.push'"), std::string::npos);
}

}  // namespace ragdoll_test
}  // namespace odm::mujoco
