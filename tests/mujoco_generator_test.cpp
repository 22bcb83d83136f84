// The Unimal body generator (unimal_generator.hpp, docs/design/0073): the same seed gives the same
// bytes; every body of a batch loads through the Unimal loader with a valid Morphology, stays in
// DERL's ranges and steps 200 random steps without diverging; designs that touch themselves at
// rest or cannot stand are refused with the reason; a seed with no valid body in N tries is an
// error naming the seed and N; settings out of range are named.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <random>
#include <regex>
#include <set>
#include <string>
#include <vector>

#include "odm_mujoco/unimal_generator.hpp"

namespace generator_test {  // named: it shares a unity unit with the other MuJoCo input tests

using namespace odm::mujoco;
using odm::Index;

GeneratedLimb straight_limb(int parent, std::array<double, 3> pos, std::array<double, 3> dir,
                            double height) {
  GeneratedLimb l;
  l.parent = parent;
  l.pos = pos;
  l.origin = pos;  // on the torso: its frame is the torso's
  l.dir = dir;
  l.height = height;
  l.joint_x = true;
  l.range_x = {-90, 0};
  l.gear_x = 150;
  return l;
}

TEST(UnimalGenerator, SameSeedSameBytesOtherSeedOtherBody) {
  GeneratorConfig cfg;
  for (int i = 0; i < 3; ++i) {
    const GeneratedUnimal a = generate_unimal(11, i, cfg), b = generate_unimal(11, i, cfg);
    EXPECT_EQ(a.xml, b.xml) << "body " << i;
    EXPECT_EQ(a.metadata, b.metadata) << "body " << i;
    EXPECT_EQ(a.name, "gen-11-000" + std::to_string(i));
    EXPECT_NE(a.xml, generate_unimal(12, i, cfg).xml) << "body " << i;
  }
  EXPECT_NE(generate_unimal(11, 0, cfg).xml, generate_unimal(11, 1, cfg).xml);
}

// Every body of a batch of 20: loads, a valid padded Morphology (12 tokens of 52, 24 action
// slots, the present cells matching the metadata), the values of DERL's lists, 200 steps.
TEST(UnimalGenerator, BatchLoadsInRangeAndSteps) {
  GeneratorConfig cfg;
  const std::set<double> densities = {500, 600, 700, 800, 900, 1000};
  const std::set<double> gears = {150, 200, 250, 300};
  std::set<std::pair<int, int>> ranges;
  for (const auto& r : derl::kJointRanges) ranges.insert({r[0], r[1]});
  std::set<std::size_t> limb_counts;
  for (int i = 0; i < 20; ++i) {
    const GeneratedUnimal g = generate_unimal(1, i, cfg);
    SCOPED_TRACE(g.name);
    ModelPtr model = load_unimal_model_from_string(g.xml, g.name);
    MujocoEnv env(model, std::make_unique<UnimalTask>(g.name));
    const odm::env::Morphology& mo = env.morphology();
    const mjModel* m = model.get();
    const Index limbs = Index(g.design.limbs.size());
    limb_counts.insert(g.design.limbs.size());
    ASSERT_GE(limbs, cfg.min_limbs);
    ASSERT_LE(limbs, cfg.max_limbs);
    EXPECT_EQ(m->nbody - 2, limbs);  // the world and the torso besides
    EXPECT_EQ(mo.joints, 12);
    EXPECT_EQ(mo.obs_per_joint, 52);
    EXPECT_EQ(mo.act_per_joint, 2);
    EXPECT_EQ(Index(mo.flat_action.size()), Index(m->nu));
    std::smatch dof;
    ASSERT_TRUE(std::regex_search(g.metadata, dof, std::regex("\"dof\": ([0-9]+)")));
    EXPECT_EQ(std::stoi(dof[1]), m->nu);
    EXPECT_NE(g.metadata.find("\"num_limbs\": " + std::to_string(limbs)), std::string::npos);
    EXPECT_EQ(mo.act_mask.count(), m->nu);
    for (Index k = 0; k < 12; ++k) EXPECT_EQ(mo.obs_mask.row(k).head(30).all(), k <= limbs);
    for (int b = 1; b < m->nbody; ++b) {
      const int geom = m->body_geomadr[b];
      EXPECT_TRUE(densities.count(std::round(m->body_mass[b] /
                                             (m->geom_type[geom] == mjGEOM_SPHERE
                                                  ? 4.0 / 3 * std::numbers::pi * std::pow(m->geom_size[3 * geom], 3)
                                                  : std::numbers::pi * std::pow(m->geom_size[3 * geom], 2) *
                                                        (2 * m->geom_size[3 * geom + 1] +
                                                         4.0 / 3 * m->geom_size[3 * geom])))))
          << body_name(m, b) << " mass " << m->body_mass[b];
      if (b == 1) continue;
      // A limb's capsule: radius 0.05, its segment 0.05 + a height of 0.2, 0.3 or 0.4.
      EXPECT_EQ(m->geom_size[3 * geom], 0.05);
      const double segment = 2 * m->geom_size[3 * geom + 1];
      EXPECT_TRUE(std::abs(segment - 0.25) < 0.015 || std::abs(segment - 0.35) < 0.015 ||
                  std::abs(segment - 0.45) < 0.015)
          << body_name(m, b) << " segment " << segment;
    }
    for (int a = 0; a < m->nu; ++a) {
      EXPECT_TRUE(gears.count(m->actuator_gear[6 * a])) << m->actuator_gear[6 * a];
      const int j = m->actuator_trnid[2 * a];
      const int lo = int(std::lround(m->jnt_range[2 * j] * 180 / std::numbers::pi));
      const int hi = int(std::lround(m->jnt_range[2 * j + 1] * 180 / std::numbers::pi));
      EXPECT_TRUE(ranges.count({lo, hi})) << joint_name(m, j) << " " << lo << " " << hi;
    }
    {  // mirror symmetric about the xz plane, as DERL requires: the centre of mass on it
      DataPtr d(mj_makeData(m));
      mj_forward(m, d.get());
      EXPECT_LT(std::abs(d->subtree_com[3 * 1 + 1]), 1e-12);
    }
    std::mt19937_64 rng{std::uint64_t(i)};
    std::uniform_real_distribution<double> u(-1, 1);
    std::vector<double> action(std::size_t(m->nu));
    env.reset(std::uint64_t(100 + i));
    for (int t = 0; t < 200; ++t) {
      for (double& a : action) a = u(rng);
      const odm::env::Step& s = env.step(action);
      ASSERT_FALSE(s.diverged) << "step " << t;
      for (Index c = 0; c < s.observation.flat.size(); ++c)
        ASSERT_TRUE(std::isfinite(s.observation.flat[c])) << "step " << t;
      if (s.done()) env.reset(std::uint64_t(1000 + t));
    }
  }
  EXPECT_GT(limb_counts.size(), 3u);  // the limb count is drawn, not fixed
}

// Written by hand: two limbs from the same point in the same direction, which overlap.
TEST(UnimalGenerator, SelfCollisionAtRestIsRefusedByName) {
  GeneratedDesign d;
  d.limbs = {straight_limb(-1, {0.1, 0, 0}, {1, 0, 0}, 0.3),
             straight_limb(-1, {0.1, 0, 0}, {1, 0, 0}, 0.3)};
  const DesignVerdict v = check_unimal_design(unimal_design_mjcf(d), "twins", 50, 0);
  EXPECT_EQ(v.reason, "self-collision at rest: geoms 'limb/0' and 'limb/1' touch");
  // Apart, the same two limbs pass the collision test (one to each side: the body lies on them).
  d.limbs[1] = straight_limb(-1, {-0.1, 0, 0}, {-1, 0, 0}, 0.3);
  EXPECT_TRUE(check_unimal_design(unimal_design_mjcf(d), "apart", 50, 0).ok());
}

// One leg slanting forward under the torso: it tips over.
TEST(UnimalGenerator, BodyThatCannotStandIsRefused) {
  GeneratedDesign d;
  d.limbs = {straight_limb(-1, {0.07, 0, -0.07}, {std::sqrt(0.5), 0, -std::sqrt(0.5)}, 0.4)};
  const std::string xml = unimal_design_mjcf(d);
  for (std::uint64_t seed : {0u, 1u, 2u}) {
    const DesignVerdict v = check_unimal_design(xml, "tipping", 50, seed);
    EXPECT_TRUE(std::regex_search(v.reason, std::regex("^cannot stand: the torso fell to [0-9.]+ above the "
                                                       "floor \\(at most 0.22 ends an episode\\) at "
                                                       "zero-action step [0-9]+ of 50$")))
        << v.reason;
  }
  // The torso's height in the file puts the lowest point FLOOR_OFFSET (0.2) above the ground:
  // the leg's end is 0.07 + 0.45 sqrt(0.5) + 0.05 below the torso centre, so z = 0.64.
  EXPECT_NE(xml.find("<body name=\"torso/0\" pos=\"0 0 0.64\">"), std::string::npos);
}

// A body whose first design fails: with one try fewer than it needed, the error names the seed,
// the body and the number of tries.
TEST(UnimalGenerator, NoValidBodyInNTriesNamesSeedAndN) {
  GeneratorConfig cfg;
  int index = -1, needed = 0;
  for (int i = 0; i < 20 && index < 0; ++i) {
    const GeneratedUnimal g = generate_unimal(5, i, cfg);
    if (g.tries > 1) index = i, needed = g.tries;
  }
  ASSERT_GE(index, 0) << "every one of 20 bodies passed at its first design";
  cfg.tries = needed - 1;
  try {
    generate_unimal(5, index, cfg);
    FAIL() << "expected no valid body";
  } catch (const odm::ValueError& e) {
    const std::string want = "odm::mujoco: generator seed 5 gave no valid body " +
                             std::to_string(index) + " in " + std::to_string(needed - 1) +
                             " tries (the last: ";
    EXPECT_EQ(std::string(e.what()).substr(0, want.size()), want) << e.what();
  }
  cfg.tries = needed;
  EXPECT_EQ(generate_unimal(5, index, cfg).tries, needed);
}

TEST(UnimalGenerator, SettingsOutOfRangeAreNamed) {
  auto message = [](GeneratorConfig c) {
    try {
      c.validate();
    } catch (const odm::ValueError& e) {
      return std::string(e.what());
    }
    return std::string("accepted");
  };
  GeneratorConfig c;
  c.max_limbs = 12;
  EXPECT_EQ(message(c), "odm::mujoco: generator setting max_limbs = 12 is out of range: must be in [2, 11]");
  c = {};
  c.min_limbs = 0;
  EXPECT_EQ(message(c), "odm::mujoco: generator setting min_limbs = 0 is out of range: must be in [1, 11]");
  c = {};
  c.tries = 0;
  EXPECT_EQ(message(c), "odm::mujoco: generator setting tries = 0 is out of range: must be in [1, 1000000]");
  c = {};
  c.stand_steps = 0;
  EXPECT_EQ(message(c), "odm::mujoco: generator setting stand_steps = 0 is out of range: must be in [1, 100000]");
}

}  // namespace generator_test
