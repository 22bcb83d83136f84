// PlanarReacher and the single-environment wrappers: dimensions and masks, determinism, reward
// and termination on hand-set states, bad input, TimeLimit, ClipAction, RecordEpisodeStatistics.
#include <gtest/gtest.h>

#include "support/error_of.hpp"

#include <cmath>
#include <cstdio>
#include <cstring>
#include <random>
#include <limits>
#include <numbers>
#include <string>
#include <vector>

#include "odm/env/clip_action.hpp"
#include "odm/env/planar_reacher.hpp"
#include "odm/env/record_episode_statistics.hpp"
#include "odm/env/time_limit.hpp"

namespace odm::env {
namespace {

// Every wrapper is itself an Environment, so they stack in any order.
static_assert(Environment<TimeLimit<PlanarReacher>>);
static_assert(Environment<ClipAction<TimeLimit<PlanarReacher>>>);
static_assert(Environment<RecordEpisodeStatistics<ClipAction<TimeLimit<PlanarReacher>>>>);

constexpr double kNan = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();

PlanarReacher reacher(Index links, bool passive = false, double success_radius = 0) {
  PlanarReacherConfig c;
  c.links = links;
  c.passive_wrist = passive;
  c.success_radius = success_radius;
  return PlanarReacher(c);
}

TEST(PlanarReacher, MorphologyOfEveryLinkCount) {
  for (Index n = 2; n <= 8; ++n) {
    const PlanarReacher env = reacher(n);
    const Morphology& m = env.morphology();
    EXPECT_NO_THROW(m.validate());
    EXPECT_EQ(m.joints, n);
    EXPECT_EQ(m.obs_per_joint, 3);
    EXPECT_EQ(m.act_per_joint, 1);
    EXPECT_EQ(m.extero, 5);
    EXPECT_EQ(m.flat_obs_size(), 3 * n + 5);
    EXPECT_EQ(m.flat_action_size(), n);
    EXPECT_EQ(m.obs_mask.count(), 3 * n);
    EXPECT_EQ(m.act_mask.count(), n);
    for (Index k = 0; k < n; ++k) {
      EXPECT_EQ(m.parent[std::size_t(k)], k - 1);
      EXPECT_EQ(m.joint_names[std::size_t(k)], "joint" + std::to_string(k));
    }
    EXPECT_TRUE((m.action_low.array() == -1).all());
    EXPECT_TRUE((m.action_high.array() == 1).all());
  }
  // Two links give the paper's reacher layout: K 2, n 3, m 1, x 5, n_s 11, n_a 2.
  EXPECT_EQ(reacher(2).morphology().flat_obs_size(), 11);
  EXPECT_EQ(reacher(2).morphology().name, "planar_reacher2");
}

TEST(PlanarReacher, PassiveWristMasksItsActuatorAndVelocity) {
  PlanarReacher env = reacher(4, true);
  const Morphology& m = env.morphology();
  EXPECT_EQ(m.name, "planar_reacher4_passive_wrist");
  EXPECT_FALSE(m.act_mask(3, 0));
  EXPECT_FALSE(m.obs_mask(3, 2));
  EXPECT_EQ(m.obs_mask.count(), 11);
  EXPECT_EQ(m.flat_obs_size(), 3 * 4 - 1 + 5);
  EXPECT_EQ(m.flat_action_size(), 3);
  for (const auto& [j, s] : m.flat_action) EXPECT_LT(j, 3);

  // The wrist swings back under its spring although no action reaches it; its velocity cell
  // stays 0 in the grid.
  const std::vector<double> q{0, 0, 0, 0.5}, v(4, 0.0);
  env.set_state(q, v, 0.1, 0.1);
  const std::vector<double> a(3, 0.0);
  for (int t = 0; t < 3; ++t) {
    const Step& s = env.step(a);
    EXPECT_EQ(s.observation.joints(3, 2), 0.0);
  }
  EXPECT_LT(env.q()[3], 0.5);
  EXPECT_LT(env.qvel()[3], 0.0);
  EXPECT_EQ(env.q()[0], 0.0);  // the actuated joints, at rest with no torque, did not move
}

TEST(PlanarReacher, RefusesBadConfigurations) {
  EXPECT_THROW(reacher(1), ValueError);
  EXPECT_THROW(reacher(9), ValueError);
  PlanarReacherConfig c;
  c.timestep = 0;
  EXPECT_THROW(PlanarReacher{c}, ValueError);
  c = {};
  c.frame_skip = 0;
  EXPECT_THROW(PlanarReacher{c}, ValueError);
  EXPECT_NE(test::error_of([] { reacher(9); }).find("links must be in 2..8, got 9"), std::string::npos);
}

TEST(PlanarReacher, FlatObservationInGymnasiumReacherOrder) {
  PlanarReacher env = reacher(2);
  const std::vector<double> q{0.3, -0.7}, v{1.5, -2.5};
  const Observation& o = env.set_state(q, v, 0.05, -0.12);
  const Eigen::Vector2d tip = env.fingertip();
  Eigen::VectorXd expected(11);
  expected << std::cos(0.3), std::cos(-0.7), std::sin(0.3), std::sin(-0.7), 0.05, -0.12, 1.5, -2.5,
      tip.x() - 0.05, tip.y() + 0.12, 0.0;
  EXPECT_EQ(o.flat, expected);
  EXPECT_EQ(o.joints(1, 0), std::cos(-0.7));
  EXPECT_EQ(o.joints(1, 1), std::sin(-0.7));
  EXPECT_EQ(o.joints(0, 2), 1.5);
  EXPECT_EQ(o.extero[0], 0.05);
}

TEST(PlanarReacher, ForwardKinematicsOnHandSetAngles) {
  PlanarReacher env = reacher(2);
  const double half = std::numbers::pi / 2;
  const std::vector<double> q{half, -half}, v(2, 0.0);
  env.set_state(q, v, 0, 0);
  // First link points up (0, 0.105), the second turns back to the x axis: (0.105, 0.105).
  EXPECT_NEAR(env.fingertip().x(), 0.105, 1e-15);
  EXPECT_NEAR(env.fingertip().y(), 0.105, 1e-15);

  PlanarReacher three = reacher(3);
  const std::vector<double> q3{std::numbers::pi, 0, 0}, v3(3, 0.0);
  three.set_state(q3, v3, 0, 0);
  EXPECT_NEAR(three.fingertip().x(), -0.21, 1e-15);
  EXPECT_NEAR(three.fingertip().y(), 0.0, 1e-15);
}

TEST(PlanarReacher, RewardOnAHandSetStateWithoutAction) {
  // Straight arm along x, at rest, target 0.1 above the fingertip: nothing moves, reward -0.1.
  PlanarReacher env = reacher(2);
  const std::vector<double> q(2, 0.0), v(2, 0.0), a(2, 0.0);
  env.set_state(q, v, 0.21, 0.1);
  const Step& s = env.step(a);
  EXPECT_NEAR(s.reward, -0.1, 1e-15);
  EXPECT_FALSE(s.terminated);
  EXPECT_FALSE(s.truncated);
  EXPECT_FALSE(s.diverged);
  EXPECT_EQ(env.q()[0], 0.0);
  EXPECT_EQ(env.q()[1], 0.0);
}

TEST(PlanarReacher, DynamicsAndControlCostByHand) {
  // From rest with u = 0.5 on joint 0 and -0.5 on joint 1, two semi-implicit Euler substeps of
  // 0.01 s with I 0.1, gear 20, damping 1: v1 = 0.01 * 10 / 0.1 = 1, q1 = 0.01;
  // v2 = 1 + 0.01 (10 - 1) / 0.1 = 1.9, q2 = 0.01 + 0.019 = 0.029.
  PlanarReacher env = reacher(2);
  const std::vector<double> q(2, 0.0), v(2, 0.0), a{0.5, -0.5};
  env.set_state(q, v, 0.0, 0.2);
  const Step& s = env.step(a);
  EXPECT_NEAR(env.qvel()[0], 1.9, 1e-14);
  EXPECT_NEAR(env.q()[0], 0.029, 1e-15);
  EXPECT_NEAR(env.qvel()[1], -1.9, 1e-14);
  EXPECT_NEAR(env.q()[1], -0.029, 1e-15);
  // Fingertip by hand from those angles, then reward = -distance - 1.0 * (0.25 + 0.25).
  const double L = 0.105, q0 = 0.029, q1 = -0.029;
  const double x = L * std::cos(q0) + L * std::cos(q0 + q1), y = L * std::sin(q0) + L * std::sin(q0 + q1);
  EXPECT_NEAR(s.reward, -std::hypot(x - 0.0, y - 0.2) - 0.5, 1e-14);

  // An action beyond the bounds saturates the torque (as MuJoCo's ctrlrange) but pays its cost.
  PlanarReacher big = reacher(2), unit = reacher(2);
  big.set_state(q, v, 0.0, 0.2);
  unit.set_state(q, v, 0.0, 0.2);
  const std::vector<double> a3{3.0, 0.0}, a1{1.0, 0.0};
  const double r3 = big.step(a3).reward, r1 = unit.step(a1).reward;
  EXPECT_EQ(big.q(), unit.q());
  EXPECT_NEAR(r3 - r1, -(9.0 - 1.0), 1e-12);
}

TEST(PlanarReacher, JointLimitStopsTheElbow) {
  PlanarReacher env = reacher(2);
  const std::vector<double> q{0, 2.999}, v{0, 5.0}, a{0, 1.0};
  env.set_state(q, v, 0, 0);
  env.step(a);
  EXPECT_EQ(env.q()[1], 3.0);
  EXPECT_LE(env.qvel()[1], 0.0);
  // Joint 0 is unlimited and wraps into (-pi, pi].
  const std::vector<double> q0{3.1, 0}, v0{5.0, 0}, a0{1.0, 0};
  env.set_state(q0, v0, 0, 0);
  env.step(a0);
  EXPECT_LT(env.q()[0], 0.0);
  EXPECT_GT(env.q()[0], -std::numbers::pi);
}

TEST(PlanarReacher, TerminatesWithinTheSuccessRadius) {
  PlanarReacher env = reacher(2, false, 0.02);
  const std::vector<double> q(2, 0.0), v(2, 0.0), a(2, 0.0);
  env.set_state(q, v, 0.2, 0.0);  // 0.01 from the fingertip
  const Step& s = env.step(a);
  EXPECT_TRUE(s.terminated);
  EXPECT_FALSE(s.truncated);
  EXPECT_NEAR(s.reward, -0.01, 1e-15);
  EXPECT_THROW(env.step(a), UsageError);  // after the end, only reset() continues
  env.set_state(q, v, 0.0, 0.2);          // far away: runs on
  EXPECT_FALSE(env.step(a).terminated);
}

TEST(PlanarReacher, AnInfiniteVelocityDivergesAndEndsTheEpisode) {
  PlanarReacher env = reacher(2);
  const std::vector<double> q(2, 0.0), v{kInf, 0.0}, a(2, 0.0);
  env.set_state(q, v, 0.1, 0.1);
  const Step& s = env.step(a);
  EXPECT_TRUE(s.diverged);
  EXPECT_TRUE(s.terminated);
  EXPECT_THROW(env.step(a), UsageError);
}

TEST(PlanarReacher, BadInputGetsAClearError) {
  PlanarReacher env = reacher(3);
  const std::vector<double> ok(3, 0.0), short_action(2, 0.0), nan_action{0, kNan, 0},
      inf_action{0, 0, -kInf};
  EXPECT_THROW(env.step(ok), UsageError);  // before reset
  env.reset(1);
  EXPECT_THROW(env.step(short_action), ShapeError);
  EXPECT_NE(test::error_of([&] { env.step(short_action); })
                .find("action has 2 entries, body 'planar_reacher3' takes 3"),
            std::string::npos);
  EXPECT_THROW(env.step(nan_action), ValueError);
  EXPECT_NE(test::error_of([&] { env.step(nan_action); }).find("action[1]"), std::string::npos);
  EXPECT_THROW(env.step(inf_action), ValueError);
  EXPECT_NE(test::error_of([&] { env.step(inf_action); }).find("action[2]"), std::string::npos);
  EXPECT_NO_THROW(env.step(ok));  // a refused action changed nothing
  EXPECT_THROW(env.set_state(short_action, ok, 0, 0), ShapeError);
  EXPECT_THROW(env.set_state(nan_action, ok, 0, 0), ValueError);
  EXPECT_THROW(env.set_state(ok, ok, kInf, 0), ValueError);
}

std::vector<double> trajectory(PlanarReacher env, std::uint64_t seed, int steps) {
  std::vector<double> out;
  const Observation& first = env.reset(seed);
  out.insert(out.end(), first.flat.data(), first.flat.data() + first.flat.size());
  std::vector<double> a(std::size_t(env.morphology().flat_action_size()));
  for (int t = 0; t < steps; ++t) {
    for (std::size_t i = 0; i < a.size(); ++i) a[i] = std::sin(0.37 * t + double(i));
    const Step& s = env.step(a);
    out.insert(out.end(), s.observation.flat.data(),
               s.observation.flat.data() + s.observation.flat.size());
    out.push_back(s.reward);
  }
  return out;
}

bool bit_identical(const std::vector<double>& a, const std::vector<double>& b) {
  return a.size() == b.size() && std::memcmp(a.data(), b.data(), a.size() * sizeof(double)) == 0;
}

TEST(PlanarReacher, SameSeedGivesABitIdenticalTrajectory) {
  const auto a = trajectory(reacher(5), 123, 200);
  EXPECT_TRUE(bit_identical(a, trajectory(reacher(5), 123, 200)));
  EXPECT_FALSE(bit_identical(a, trajectory(reacher(5), 124, 200)));
  // Re-seeding one instance replays it too (no state leaks across episodes).
  PlanarReacher env = reacher(5);
  trajectory(env, 7, 30);
  EXPECT_TRUE(bit_identical(trajectory(env, 123, 200), a));
}

TEST(PlanarReacher, TargetsAreInsideTheReachableDisc) {
  PlanarReacher env = reacher(2);
  double largest = 0;
  for (std::uint64_t seed = 0; seed < 500; ++seed) {
    env.reset(seed);
    largest = std::max(largest, env.target().norm());
  }
  EXPECT_LE(largest, 0.2);
  EXPECT_GT(largest, 0.19);  // and they do spread over it
}

// The task is learnable: the reward separates doing nothing from flailing, and reaching from doing
// nothing. Mean 50-step returns over 20 episodes of three policies: uniform random actions, zero
// actions, and a Jacobian-transpose controller a = clip(10 J^T (target - tip) - 0.03 qvel), which a
// policy can represent from its observation. These give the PPO learning test its thresholds.
double mean_return(Index links, int policy) {
  PlanarReacherConfig c;
  c.links = links;
  PlanarReacher env(c);
  std::mt19937_64 rng(77);
  std::uniform_real_distribution<double> u(-1, 1);
  const auto width = static_cast<std::size_t>(links);
  std::vector<double> a(width), phi(width);
  double total = 0;
  for (int episode = 0; episode < 20; ++episode) {
    env.reset(1000 + std::uint64_t(episode));
    for (int t = 0; t < 50; ++t) {
      const Eigen::Vector2d e = env.target() - env.fingertip();
      double p = 0;
      for (Index k = 0; k < links; ++k) phi[std::size_t(k)] = (p += env.q()[k]);
      for (Index k = 0; k < links; ++k) {
        double jte = 0;  // (J^T e)_k: joint k moves every link from k on
        for (Index j = k; j < links; ++j)
          jte += env.link_length() * (-std::sin(phi[std::size_t(j)]) * e.x() +
                                      std::cos(phi[std::size_t(j)]) * e.y());
        a[std::size_t(k)] = policy == 0   ? u(rng)
                            : policy == 1 ? 0.0
                                          : std::clamp(10 * jte - 0.03 * env.qvel()[k], -1.0, 1.0);
      }
      total += env.step(a).reward;
    }
  }
  return total / 20;
}

TEST(PlanarReacher, ReachingBeatsStillnessWhichBeatsRandomActions) {
  for (Index links : {2, 5}) {
    const double random = mean_return(links, 0), still = mean_return(links, 1),
                 reach = mean_return(links, 2);
    std::printf("planar_reacher%ld, mean return of 50 steps: random %.2f, zero %.2f, reaching %.2f\n",
                long(links), random, still, reach);
    EXPECT_LT(random, still - 20);
    EXPECT_GT(reach, still + 4);
  }
}

// TimeLimit ------------------------------------------------------------------------------------

TEST(TimeLimit, TruncatesAtExactlyMaxSteps) {
  TimeLimit<PlanarReacher> env(reacher(2), 5);
  const std::vector<double> a(2, 0.1);
  for (int episode = 0; episode < 2; ++episode) {
    env.reset(std::uint64_t(episode));
    for (Index t = 1; t <= 5; ++t) {
      const Step& s = env.step(a);
      EXPECT_EQ(s.truncated, t == 5) << "step " << t;
      EXPECT_FALSE(s.terminated);
      EXPECT_EQ(env.elapsed_steps(), t);
    }
    EXPECT_THROW(env.step(a), UsageError);
  }
  EXPECT_THROW(TimeLimit<PlanarReacher>(reacher(2), 0), ValueError);
}

TEST(TimeLimit, ATerminationBeforeTheLimitIsNotATruncation) {
  TimeLimit<PlanarReacher> env(reacher(2, false, 1.0), 5);  // success radius covers everything
  env.reset(0);
  const std::vector<double> a(2, 0.0);
  const Step& s = env.step(a);
  EXPECT_TRUE(s.terminated);
  EXPECT_FALSE(s.truncated);
  // At the limit both can hold, as in Gymnasium.
  TimeLimit<PlanarReacher> one(reacher(2, false, 1.0), 1);
  one.reset(0);
  const Step& both = one.step(a);
  EXPECT_TRUE(both.terminated);
  EXPECT_TRUE(both.truncated);
}

TEST(TimeLimit, PassesTheInnerStepThroughUnchanged) {
  TimeLimit<PlanarReacher> wrapped(reacher(3), 100);
  PlanarReacher raw = reacher(3);
  wrapped.reset(5);
  raw.reset(5);
  const std::vector<double> a{0.2, -0.4, 0.9};
  for (int t = 0; t < 10; ++t) {
    const Step& w = wrapped.step(a);
    const Step& r = raw.step(a);
    EXPECT_EQ(w.observation.flat, r.observation.flat);
    EXPECT_EQ(w.observation.joints, r.observation.joints);
    EXPECT_EQ(w.reward, r.reward);
  }
}

// ClipAction -----------------------------------------------------------------------------------

TEST(ClipAction, InnerSeesTheClippedAction) {
  ClipAction<PlanarReacher> clipped(reacher(2));
  PlanarReacher raw = reacher(2);
  clipped.reset(3);
  raw.reset(3);
  const std::vector<double> wild{3.0, -0.2}, tame{1.0, -0.2};
  const Step& c = clipped.step(wild);
  const Step& r = raw.step(tame);
  EXPECT_EQ(c.observation.flat, r.observation.flat);
  EXPECT_EQ(c.reward, r.reward);  // the control cost of the action that was applied
  EXPECT_EQ(clipped.last_clipped_action()[0], 1.0);
  EXPECT_EQ(clipped.last_clipped_action()[1], -0.2);
  EXPECT_EQ(wild[0], 3.0);  // the caller's (stored) action is untouched

  const std::vector<double> nan_action{kNan, 0}, inf_action{kInf, 0}, short_action{0};
  EXPECT_THROW(clipped.step(nan_action), ValueError);  // not hidden by clipping
  EXPECT_THROW(clipped.step(inf_action), ValueError);
  EXPECT_THROW(clipped.step(short_action), ShapeError);
}

// RecordEpisodeStatistics ----------------------------------------------------------------------

TEST(RecordEpisodeStatistics, ReturnAndLengthAtTheEnd) {
  RecordEpisodeStatistics<TimeLimit<PlanarReacher>> env(TimeLimit<PlanarReacher>(reacher(2), 4));
  const std::vector<double> a(2, 0.3);
  for (int episode = 0; episode < 2; ++episode) {
    env.reset(std::uint64_t(10 + episode));
    double ret = 0;
    for (int t = 1; t <= 4; ++t) {
      const Step& s = env.step(a);
      ret += s.reward;
      if (t < 4) {
        EXPECT_EQ(s.episode.length, 0);
      } else {
        EXPECT_TRUE(s.truncated);
        EXPECT_EQ(s.episode.length, 4);
        EXPECT_DOUBLE_EQ(s.episode.episode_return, ret);
      }
    }
    EXPECT_EQ(env.episodes(), episode + 1);
    EXPECT_DOUBLE_EQ(env.last_episode().episode_return, ret);
  }
}

TEST(RecordEpisodeStatistics, KeepsWhatAnInnerRecorderFilled) {
  using Once = RecordEpisodeStatistics<TimeLimit<PlanarReacher>>;
  RecordEpisodeStatistics<Once> twice(Once(TimeLimit<PlanarReacher>(reacher(2), 3)));
  twice.reset(0);
  const std::vector<double> a(2, 0.0);
  twice.step(a);
  twice.step(a);
  const Step& s = twice.step(a);
  EXPECT_EQ(s.episode.length, 3);
  EXPECT_DOUBLE_EQ(s.episode.episode_return, twice.inner().last_episode().episode_return);
  EXPECT_EQ(twice.inner().episodes(), 1);
  EXPECT_EQ(twice.episodes(), 1);
}

}  // namespace
}  // namespace odm::env
