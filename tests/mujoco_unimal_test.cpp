// Unimal bodies: MetaMorph's 52 features per limb, padding to 12 limbs / 24 action slots, the
// flat-terrain task, bad files, and all 100 Unimal-100 bodies (skipped when the data is absent).
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <regex>
#include <string>
#include <vector>

#include "odm_mujoco/unimal.hpp"

namespace {

using namespace odm::mujoco;
using odm::Index;
namespace fs = std::filesystem;

const fs::path kUnimalDir = fs::path(ODM_DATA_DIR) / "unimal-100";

// A small unimal written here: torso, limb/0 (limby only, gear 300), limb/1 under it (both joints).
const char* kSmallUnimal = R"(<mujoco model="unimal">
  <compiler angle="degree"/>
  <size njmax="2000"/>
  <option timestep=".005"/>
  <default><motor ctrlrange="-1 1" ctrllimited="true"/></default>
  <worldbody>
    <body name="torso/0" pos="0 0 0.5">
      <joint name="root" type="free"/>
      <geom name="torso/0" type="sphere" size="0.1" density="1000"/>
      <body name="limb/0" pos="0.1 0 0">
        <joint name="limby/0" type="hinge" limited="true" range="-30 0" pos="-0.05 0 0" axis="0 1 0" damping="1"/>
        <geom name="limb/0" type="capsule" fromto="0 0 0 0.25 0 0" size="0.05" density="900"/>
        <body name="limb/1" pos="0.25 0 0">
          <joint name="limbx/1" type="hinge" limited="true" range="-30 60" axis="1 0 0" damping="1"/>
          <joint name="limby/1" type="hinge" limited="true" range="-60 30" axis="0 1 0" damping="1"/>
          <geom name="limb/1" type="capsule" fromto="0 0 0 0 0 -0.3" size="0.04" density="900"/>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor joint="limby/0" gear="300" name="limby/0"/>
    <motor joint="limbx/1" gear="150" name="limbx/1"/>
    <motor joint="limby/1" gear="200" name="limby/1"/>
  </actuator>
</mujoco>)";

fs::path write_temp(const std::string& name, const std::string& text) {
  const fs::path p = fs::temp_directory_path() / ("odm_unimal_test_" + name);
  std::ofstream(p) << text;
  return p;
}

TEST(Unimal, MorphologyIsPaddedToTwelveLimbs) {
  MujocoEnv env = make_unimal_env(write_temp("small.xml", kSmallUnimal));
  const auto& mo = env.morphology();
  EXPECT_EQ(mo.joints, 12);
  EXPECT_EQ(mo.obs_per_joint, 52);
  EXPECT_EQ(mo.act_per_joint, 2);
  EXPECT_EQ(mo.joints * mo.obs_per_joint, 624);  // the paper's n_s for unimal
  EXPECT_EQ(mo.joints * mo.act_per_joint, 24);   // and n_a: the padded slots
  EXPECT_EQ(mo.extero, 0);                       // flat terrain: no height field
  EXPECT_EQ(mo.flat_action_size(), 3);
  EXPECT_EQ(mo.flat_obs_size(), 3 * 30 + 3 * 11);
  EXPECT_EQ(mo.parent[0], -1);
  EXPECT_EQ(mo.parent[1], 0);
  EXPECT_EQ(mo.parent[2], 1);
  EXPECT_EQ(mo.joint_names[1], "limb/0");
  // Masks: torso has no joint slots; limb/0 only the limby slot (1); limb/1 both; rest padding.
  EXPECT_EQ(mo.obs_mask.row(0).count(), 30);
  EXPECT_EQ(mo.obs_mask.row(1).count(), 41);
  EXPECT_FALSE(mo.obs_mask(1, 30));
  EXPECT_TRUE(mo.obs_mask(1, 41));
  EXPECT_EQ(mo.obs_mask.row(2).count(), 52);
  for (Index k = 3; k < 12; ++k) EXPECT_EQ(mo.obs_mask.row(k).count(), 0) << k;
  EXPECT_EQ(mo.act_mask.count(), 3);
  EXPECT_FALSE(mo.act_mask(1, 0));
  EXPECT_TRUE(mo.act_mask(1, 1));
  EXPECT_EQ(mo.flat_action[1], (std::pair<Index, Index>{2, 0}));
  // The floor was added, and the constraint rows capped.
  EXPECT_GE(mj_name2id(env.model(), mjOBJ_GEOM, "floor"), 0);
  EXPECT_EQ(env.model()->njmax, 500);
}

TEST(Unimal, FiftyTwoFeaturesPerLimb) {
  MujocoEnv env = make_unimal_env(write_temp("small.xml", kSmallUnimal));
  env.reset(0);
  const mjModel* m = env.model();
  mjData* d = env.data();
  // A hand-set state: limb/0's joint at the bottom of its range, limb/1's limbx at the top.
  const int j0 = mj_name2id(m, mjOBJ_JOINT, "limby/0"), j1 = mj_name2id(m, mjOBJ_JOINT, "limbx/1");
  d->qpos[m->jnt_qposadr[j0]] = m->jnt_range[2 * j0];
  d->qpos[m->jnt_qposadr[j1]] = m->jnt_range[2 * j1 + 1];
  d->qvel[m->jnt_dofadr[j0]] = 0.7;
  mj_forward(m, d);
  odm::env::Observation obs;
  obs.resize(env.morphology());
  env.task().observe(m, d, obs);
  const auto& g = obs.joints;
  for (int i = 0; i < 3; ++i) EXPECT_EQ(g(0, i), 0.0);  // torso relative to itself
  const int limb0 = 2;                                  // body id of limb/0
  for (int i = 0; i < 3; ++i) EXPECT_EQ(g(1, i), d->xpos[3 * limb0 + i] - d->xpos[3 + i]);
  for (int i = 0; i < 4; ++i) EXPECT_EQ(g(1, 9 + i), d->xquat[4 * limb0 + i]);
  for (int i = 0; i < 3; ++i) EXPECT_EQ(g(1, 13 + i), m->body_pos[3 * limb0 + i]);
  EXPECT_DOUBLE_EQ(g(1, 13), 0.1);
  EXPECT_EQ(g(1, 27), m->body_mass[limb0]);
  EXPECT_DOUBLE_EQ(g(1, 28), 0.05);   // capsule radius
  EXPECT_DOUBLE_EQ(g(1, 29), 0.125);  // capsule half-length
  // limb/0's limby slot (features 41..51).
  EXPECT_DOUBLE_EQ(g(1, 41), 0.0);  // qpos at the range's low end scales to 0
  EXPECT_DOUBLE_EQ(g(1, 42), 0.7);
  EXPECT_DOUBLE_EQ(g(1, 43), -0.05);  // joint pos
  EXPECT_NEAR(g(1, 46), -30 * M_PI / 180, 1e-12);
  EXPECT_DOUBLE_EQ(g(1, 47), 0.0);
  EXPECT_DOUBLE_EQ(g(1, 49), 1.0);                             // axis y
  EXPECT_DOUBLE_EQ(g(1, 51), 300.0);                           // gear
  for (int i = 30; i < 41; ++i) EXPECT_EQ(g(1, i), 0.0) << i;  // absent limbx slot
  // limb/1's limbx slot: qpos at the top scales to 1; gear 150.
  EXPECT_DOUBLE_EQ(g(2, 30), 1.0);
  EXPECT_DOUBLE_EQ(g(2, 40), 150.0);
  // Linear velocity of limb/0 from MuJoCo's own object velocity (world frame).
  double vel[6];
  mj_objectVelocity(m, d, mjOBJ_BODY, limb0, vel, 0);
  for (int i = 0; i < 3; ++i) {
    EXPECT_EQ(g(1, 3 + i), vel[3 + i]);
    EXPECT_EQ(g(1, 6 + i), vel[i]);
  }
  EXPECT_NE(vel[5], 0.0);  // the joint velocity makes it move
  // Padding rows are zero; flat = present cells in order.
  EXPECT_TRUE(g.bottomRows(9).isZero());
  odm::env::Observation copy = obs;
  copy.flatten(env.morphology());
  EXPECT_EQ(copy.flat, obs.flat);
}

TEST(Unimal, RewardIsTorsoVelocityAndFallEndsTheEpisode) {
  MujocoEnv env = make_unimal_env(write_temp("small.xml", kSmallUnimal));
  env.reset(0);
  auto& task = static_cast<UnimalTask&>(env.task());
  const double start = task.start_height();
  EXPECT_NEAR(start, 0.5, 1e-12);
  env.data()->qvel[0] = 2.0;  // torso moving along +x
  const double x0 = env.data()->xpos[3];
  const auto& s = env.step(std::vector<double>{0.1, 0.2, 0.3});
  EXPECT_DOUBLE_EQ(s.reward, (env.data()->xpos[3] - x0) / 0.02);
  EXPECT_GT(s.reward, 0.5);
  // Hand-set heights: just above and below half the start height.
  env.data()->qpos[2] = 0.26;
  mj_kinematics(env.model(), env.data());
  EXPECT_FALSE(env.task().terminated(env.model(), env.data()));
  env.data()->qpos[2] = 0.24;
  mj_kinematics(env.model(), env.data());
  EXPECT_TRUE(env.task().terminated(env.model(), env.data()));
  // With zero actions the one-legged test body tips over: terminated (not truncated) within 1000.
  env.reset(1);
  bool ended = false;
  for (int t = 0; t < 1000 && !ended; ++t) {
    const auto& st = env.step(std::vector<double>{0, 0, 0});
    ended = st.done();
    if (ended) {
      EXPECT_TRUE(st.terminated);
      EXPECT_FALSE(st.truncated);
    }
  }
  EXPECT_TRUE(ended);
}

TEST(Unimal, DeterministicForASeed) {
  MujocoEnv a = make_unimal_env(write_temp("small.xml", kSmallUnimal));
  MujocoEnv b = make_unimal_env(write_temp("small.xml", kSmallUnimal));
  EXPECT_EQ(a.reset(9).flat, b.reset(9).flat);
  for (int t = 0; t < 50; ++t) {
    const std::vector<double> act = {std::sin(t * 0.3), std::cos(t * 0.2), 0.5};
    const auto& sa = a.step(act);
    ASSERT_EQ(sa.observation.flat, b.step(act).observation.flat);
    if (sa.done()) break;
  }
}

TEST(Unimal, BadFilesAreNamed) {
  auto expect_error = [](const std::string& xml, const std::string& needle) {
    const fs::path p = write_temp("bad.xml", xml);
    try {
      make_unimal_env(p);
      ADD_FAILURE() << "no throw, wanted " << needle;
    } catch (const odm::ValueError& e) {
      EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
    }
  };
  std::string wrong_name = kSmallUnimal;
  wrong_name.replace(wrong_name.find("\"limbx/1\" type"), 9, "\"knee/1\"");
  wrong_name.replace(wrong_name.find("joint=\"limbx/1\""), 15, "joint=\"knee/1\"");
  expect_error(wrong_name, "'knee/1' is not a hinge named limbx/N or limby/N");
  expect_error("<mujoco><option/></mujoco>", "no <worldbody>");
  expect_error("<mujoco><worldbody><body></worldbody></mujoco>", "bad.xml");
  std::string many = "<mujoco><worldbody><body name='torso/0'><freejoint/><geom size='.1'/>";
  for (int i = 0; i < 12; ++i)
    many += "<body name='limb/" + std::to_string(i) + "'><geom size='.1'/></body>";
  many += "</body></worldbody></mujoco>";
  expect_error(many, "more than 12");
  try {
    make_unimal_env("/no/such/unimal.xml");
    ADD_FAILURE();
  } catch (const odm::ValueError& e) {
    EXPECT_NE(std::string(e.what()).find("/no/such/unimal.xml"), std::string::npos);
  }
}

int json_int(const std::string& text, const std::string& key) {
  std::smatch match;
  if (!std::regex_search(text, match, std::regex("\"" + key + "\"\\s*:\\s*([0-9]+)"))) return -1;
  return std::stoi(match[1]);
}

TEST(Unimal, AllHundredBodiesLoadAndStep) {
  if (!fs::is_directory(kUnimalDir / "xml"))
    GTEST_SKIP() << "no Unimal-100 data at " << kUnimalDir
                 << " (configure with -DODM_DATA_DIR=<folder holding unimal-100/>)";
  int bodies = 0;
  for (const auto& entry : fs::directory_iterator(kUnimalDir / "xml")) {
    if (entry.path().extension() != ".xml") continue;
    ++bodies;
    const std::string stem = entry.path().stem().string();
    SCOPED_TRACE(stem);
    MujocoEnv env = make_unimal_env(entry.path());
    const auto& mo = env.morphology();
    ASSERT_EQ(mo.joints, 12);
    ASSERT_EQ(mo.obs_per_joint, 52);
    ASSERT_EQ(mo.act_per_joint, 2);
    // Cross-check with the body's own metadata: dof actuators, num_limbs limbs plus the torso.
    std::ifstream meta(kUnimalDir / "metadata" / (stem + ".json"));
    ASSERT_TRUE(meta) << "no metadata";
    const std::string text((std::istreambuf_iterator<char>(meta)),
                           std::istreambuf_iterator<char>());
    const int dof = json_int(text, "dof"), limbs = json_int(text, "num_limbs");
    EXPECT_EQ(mo.flat_action_size(), dof);
    Index present = 0;
    for (Index k = 0; k < 12; ++k) present += mo.obs_mask.row(k).any();
    EXPECT_EQ(present, limbs + 1);
    EXPECT_EQ(mo.flat_obs_size(), 30 * present + 11 * dof);
    const auto& first = env.reset(std::uint64_t(bodies));
    ASSERT_TRUE(first.flat.allFinite());
    std::vector<double> act(static_cast<std::size_t>(dof));
    int steps = 0;
    for (int t = 0; t < 100; ++t, ++steps) {
      for (std::size_t i = 0; i < act.size(); ++i) act[i] = std::sin(0.37 * t + 1.3 * double(i));
      const auto& s = env.step(act);
      ASSERT_FALSE(s.diverged) << "step " << t;
      ASSERT_TRUE(s.observation.flat.allFinite()) << "step " << t;
      if (s.done()) env.reset(std::uint64_t(t));
    }
    EXPECT_EQ(steps, 100);
  }
  EXPECT_EQ(bodies, 100);
}

}  // namespace
