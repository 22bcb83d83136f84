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

namespace unimal_test {  // named: its helpers share a unity unit with mujoco_env_test (0059)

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
  EXPECT_EQ(mo.extero, 1410);  // the height patch, zeros on flat ground (docs/design/0054)
  EXPECT_EQ(mo.flat_action_size(), 3);
  EXPECT_EQ(mo.flat_obs_size(), 3 * 30 + 3 * 11 + 1410);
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
  // MetaMorph's floor was added, and its constraint sizes set.
  EXPECT_GE(mj_name2id(env.model(), mjOBJ_GEOM, "floor/0"), 0);
  EXPECT_EQ(env.model()->njmax, 1000);
  EXPECT_EQ(env.model()->nconmax, 200);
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
  // body_xpos: x relative to the torso's x; y and z as they are (agent.py).
  EXPECT_EQ(g(0, 0), 0.0);
  EXPECT_EQ(g(0, 1), d->xpos[3 + 1]);
  EXPECT_EQ(g(0, 2), d->xpos[3 + 2]);
  EXPECT_GT(g(0, 2), 1.0);  // the torso stands on the floor box's top face at z = 1
  const int limb0 = 2;      // body id of limb/0
  EXPECT_EQ(g(1, 0), d->xpos[3 * limb0] - d->xpos[3]);
  EXPECT_EQ(g(1, 1), d->xpos[3 * limb0 + 1]);
  EXPECT_EQ(g(1, 2), d->xpos[3 * limb0 + 2]);
  for (int i = 0; i < 4; ++i) EXPECT_EQ(g(1, 9 + i), d->xquat[4 * limb0 + i]);
  for (int i = 0; i < 3; ++i) EXPECT_EQ(g(1, 13 + i), m->body_pos[3 * limb0 + i]);
  EXPECT_DOUBLE_EQ(g(1, 13), 0.1);
  // The rest of MetaMorph's limb order: body_ipos 16-18, body_iquat 19-22, geom_quat 23-26.
  for (int i = 0; i < 3; ++i) EXPECT_EQ(g(1, 16 + i), m->body_ipos[3 * limb0 + i]) << i;
  for (int i = 0; i < 4; ++i) EXPECT_EQ(g(1, 19 + i), m->body_iquat[4 * limb0 + i]) << i;
  const int geom0 = m->body_geomadr[limb0];
  for (int i = 0; i < 4; ++i) EXPECT_EQ(g(1, 23 + i), m->geom_quat[4 * geom0 + i]) << i;
  EXPECT_DOUBLE_EQ(g(1, 16), 0.125);  // the capsule's centre along x
  EXPECT_EQ(g(1, 27), m->body_mass[limb0]);
  EXPECT_DOUBLE_EQ(g(1, 28), 0.05);   // capsule radius
  EXPECT_DOUBLE_EQ(g(1, 29), 0.125);  // capsule half-length
  // limb/0's limby slot (features 41..51).
  EXPECT_DOUBLE_EQ(g(1, 41), 0.0);  // qpos at the range's low end scales to 0
  EXPECT_DOUBLE_EQ(g(1, 42), 0.7);
  EXPECT_DOUBLE_EQ(g(1, 43), -0.05);  // joint pos 43-45
  EXPECT_EQ(g(1, 44), 0.0);
  EXPECT_EQ(g(1, 45), 0.0);
  EXPECT_NEAR(g(1, 46), -30 * M_PI / 180, 1e-12);
  EXPECT_DOUBLE_EQ(g(1, 47), 0.0);
  EXPECT_EQ(g(1, 48), 0.0);  // axis 48-50
  EXPECT_DOUBLE_EQ(g(1, 49), 1.0);
  EXPECT_EQ(g(1, 50), 0.0);
  EXPECT_DOUBLE_EQ(g(1, 51), 300.0);                           // gear
  for (int i = 30; i < 41; ++i) EXPECT_EQ(g(1, i), 0.0) << i;  // absent limbx slot
  // limb/1's limbx slot: qpos at the top scales to 1; gear 150.
  EXPECT_DOUBLE_EQ(g(2, 30), 1.0);
  EXPECT_DOUBLE_EQ(g(2, 40), 150.0);
  // Velocities of limb/0's frame origin (world frame), computed another way: after mj_forward,
  // MuJoCo's object velocity of the regular body frame (mjOBJ_XBODY, not the inertial frame)
  // from cvel equals mujoco-py's Jacobian times qvel (body_xvelp, body_xvelr) that the task uses.
  double vel[6];
  mj_objectVelocity(m, d, mjOBJ_XBODY, limb0, vel, 0);
  for (int i = 0; i < 3; ++i) {
    EXPECT_NEAR(g(1, 3 + i), vel[3 + i], 1e-12);
    EXPECT_NEAR(g(1, 6 + i), vel[i], 1e-12);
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
  // MetaMorph's threshold: half of (0.5 in the file - FLOOR_OFFSET 0.2), above the ground (z = 1).
  EXPECT_NEAR(task.fall_threshold(), 0.15, 1e-15);
  env.data()->qvel[0] = 2.0;  // torso moving along +x
  const double x0 = env.data()->xpos[3];
  const auto& s = env.step(std::vector<double>{0.1, 0.2, 0.3});
  EXPECT_DOUBLE_EQ(s.reward, (env.data()->xpos[3] - x0) / 0.02);
  EXPECT_GT(s.reward, 0.5);
  // Hand-set heights around the threshold: the height is rounded to 3 decimals, then <= ends.
  const auto fallen_at = [&](double z) {
    env.data()->qpos[2] = z;
    mj_kinematics(env.model(), env.data());
    return env.task().terminated(env.model(), env.data());
  };
  EXPECT_FALSE(fallen_at(1.152));
  EXPECT_FALSE(fallen_at(1.1506));  // rounds to 0.151
  EXPECT_TRUE(fallen_at(1.1504));   // rounds to 0.150
  EXPECT_TRUE(fallen_at(1.15));
  EXPECT_TRUE(fallen_at(1.1));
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

// MetaMorph's rewrites of a Unimal file (agent.py modify_xml_attributes, merge_agent_with_base,
// floor.py, camera.py, config.py), each read back from the compiled model of a real body.
TEST(Unimal, SimulatedAsMetaMorphRewritesIt) {
  const fs::path file = kUnimalDir / "xml" / "floor-1409-0-12-01-12-30-07.xml";
  if (!fs::is_regular_file(file)) GTEST_SKIP() << "no " << file;
  MujocoEnv env = make_unimal_env(file);
  const mjModel* m = env.model();
  // The file says filterparent="disable", njmax 2000, nconmax 500; MetaMorph: enable, 1000, 200.
  EXPECT_EQ(m->opt.disableflags & mjDSBL_FILTERPARENT, 0);
  EXPECT_EQ(m->njmax, 1000);
  EXPECT_EQ(m->nconmax, 200);
  EXPECT_DOUBLE_EQ(m->opt.timestep, 0.005);
  // The floor: box "floor/0", half-size 100 x 100 x 1 (configs/ft.yaml) at the origin, the
  // default class's friction.
  const int floor = mj_name2id(m, mjOBJ_GEOM, "floor/0");
  ASSERT_EQ(floor, 0);
  EXPECT_EQ(m->geom_type[floor], mjGEOM_BOX);
  EXPECT_EQ(m->geom_bodyid[floor], 0);
  const double half_size[3] = {100, 100, 1};
  for (int i = 0; i < 3; ++i) {
    EXPECT_EQ(m->geom_size[3 * floor + i], half_size[i]) << i;
    EXPECT_EQ(m->geom_pos[3 * floor + i], 0.0) << i;
  }
  const double friction[3] = {0.7, 0.1, 0.1};
  for (int g = 0; g < m->ngeom; ++g) {  // floor and every limb: condim 3, friction 0.7 0.1 0.1
    EXPECT_EQ(m->geom_condim[g], 3) << g;
    for (int i = 0; i < 3; ++i) EXPECT_EQ(m->geom_friction[3 * g + i], friction[i]) << g;
  }
  // No contact excludes (the file's limb/13:limb/14 is not carried over by MetaMorph's merge).
  EXPECT_EQ(m->nexclude, 0);
  // The torso lifted by the terrain height: 0.75 in the file, 1.75 here.
  const int torso = mj_name2id(m, mjOBJ_BODY, "torso/0");
  ASSERT_EQ(torso, 1);
  EXPECT_DOUBLE_EQ(m->body_pos[3 * torso + 2], 1.75);
  // Fall rule: half of (0.75 - 0.2).
  EXPECT_DOUBLE_EQ(static_cast<const UnimalTask&>(env.task()).fall_threshold(), 0.275);
  // Cameras: the fixed two in the world, then the file's "side" and MetaMorph's nine on the torso.
  const std::vector<std::string> cameras = {
      "patrol_view", "tune_camera", "side",      "incline_view", "mani_view",  "obstacle_view",
      "ft_view",     "vt_view",     "left_view", "top_down",     "front_view", "rear_view"};
  ASSERT_EQ(m->ncam, int(cameras.size()));
  for (int c = 0; c < m->ncam; ++c) {
    EXPECT_EQ(mj_id2name(m, mjOBJ_CAMERA, c), cameras[std::size_t(c)]) << c;
    EXPECT_EQ(m->cam_bodyid[c], c < 2 ? 0 : torso) << c;
    EXPECT_EQ(m->cam_mode[c], c < 2 ? mjCAMLIGHT_FIXED : mjCAMLIGHT_TRACKCOM) << c;
  }
  EXPECT_NEAR(m->cam_fovy[0], 50, 1e-12);
  // In the world: the light, the floor, then the fixed cameras (ft.yaml runs Agent, then Floor,
  // and each inserts at index 1), then the body.
  const std::string text = metamorph_unimal_xml(read_text_file(file), file.string());
  const auto light = text.find("<light"), floor_at = text.find("\"floor/0\""),
             patrol = text.find("\"patrol_view\""), body = text.find("<body name=\"torso/0\"");
  ASSERT_NE(light, std::string::npos);
  EXPECT_LT(light, floor_at);
  EXPECT_LT(floor_at, patrol);
  EXPECT_LT(patrol, body);
  // Sensors: the file's, in its order (imu_vel reads 0:9, TerminateOnRotation 9:12, touch 12:).
  const int types[] = {mjSENS_ACCELEROMETER, mjSENS_GYRO, mjSENS_VELOCIMETER, mjSENS_SUBTREEANGMOM};
  ASSERT_EQ(m->nsensor, 4 + 9);  // and one touch sensor per body (torso + 8 limbs)
  for (int i = 0; i < 4; ++i) EXPECT_EQ(m->sensor_type[i], types[i]) << i;
  for (int i = 4; i < m->nsensor; ++i) EXPECT_EQ(m->sensor_type[i], mjSENS_TOUCH) << i;
  EXPECT_EQ(m->nsensordata, 12 + 9);
  // Actuator k drives the k-th hinge in body order, so MetaMorph's gear rows (actuator order) and
  // joint rows (joint order) pair up as our per-joint gear does.
  for (int a = 0; a < m->nu; ++a) EXPECT_EQ(m->actuator_trnid[2 * a], a + 1) << a;
}

TEST(Unimal, RewritesWhatTheFileLacks) {
  // The small body has no <flag>, no default geom, no <contact> and no cameras: all are added.
  MujocoEnv env = make_unimal_env(write_temp("small.xml", kSmallUnimal));
  const mjModel* m = env.model();
  EXPECT_EQ(m->opt.disableflags & mjDSBL_FILTERPARENT, 0);
  EXPECT_EQ(m->nconmax, 200);
  EXPECT_EQ(m->ncam, 11);
  EXPECT_EQ(m->geom_condim[0], 3);
  EXPECT_EQ(m->geom_friction[0], 0.7);
  EXPECT_DOUBLE_EQ(m->body_pos[5], 1.5);
}

TEST(Unimal, HostileNumbersAreNamedNotCrashed) {
  auto error_of = [](const std::string& xml) -> std::string {
    try {
      load_unimal_model_from_string(xml, "hostile.xml");
    } catch (const odm::ValueError& e) {
      return e.what();
    }
    return "";
  };
  auto with_njmax = [](const std::string& value) {
    std::string x = kSmallUnimal;
    const std::string needle = "njmax=\"2000\"";
    x.replace(x.find(needle), needle.size(), "njmax=\"" + value + "\"");
    return x;
  };
  // 30,000 digits once sent a regex off the stack (SIGSEGV); 23 digits gave a bare "stol".
  std::string e = error_of(with_njmax(std::string(30000, '7')));
  EXPECT_NE(e.find("<size> njmax"), std::string::npos) << e;
  EXPECT_NE(e.find("30000 characters"), std::string::npos) << e;
  EXPECT_NE(e.find("[-1, 2147483647]"), std::string::npos) << e;
  e = error_of(with_njmax("12345678901234567890123"));
  EXPECT_NE(e.find("njmax = \"12345678901234567890123\" is out of range"), std::string::npos) << e;
  e = error_of(with_njmax("12x"));
  EXPECT_NE(e.find("njmax = \"12x\" is not a whole number"), std::string::npos) << e;
  // The torso position is parsed strictly too.
  std::string pos = kSmallUnimal;
  pos.replace(pos.find("pos=\"0 0 0.5\""), 13, "pos=\"0 0 nan\"");
  e = error_of(pos);
  EXPECT_NE(e.find("torso/0 pos = \"0 0 nan\" is not 3 finite numbers"), std::string::npos) << e;
  // Deep nesting is scanned with a stack, not recursion.
  std::string deep = "<mujoco><worldbody>";
  for (int i = 0; i < 100000; ++i) deep += "<body>";
  e = error_of(deep);
  EXPECT_NE(e.find("never closed"), std::string::npos) << e;
}

TEST(Unimal, TimestepOutOfRangeIsRefused) {
  for (const char* ts : {"-0.005", "0", "5", "1e300"}) {
    std::string x = kSmallUnimal;
    const std::string needle = "timestep=\".005\"";
    x.replace(x.find(needle), needle.size(), std::string("timestep=\"") + ts + "\"");
    try {
      load_unimal_model_from_string(x, "ts.xml");
      ADD_FAILURE() << ts << " accepted";
    } catch (const odm::ValueError& e) {
      const std::string w = e.what();
      EXPECT_NE(w.find("option timestep = "), std::string::npos) << w;
      EXPECT_NE(w.find("must be in (0, 0.1]"), std::string::npos) << w;
      EXPECT_NE(w.find("ts.xml"), std::string::npos) << w;
    }
  }
  // The gym loader checks it too.
  try {
    load_model_from_string(R"(<mujoco><option timestep="-1"/><worldbody/></mujoco>)", "neg.xml");
    ADD_FAILURE();
  } catch (const odm::ValueError& e) {
    EXPECT_NE(std::string(e.what()).find("timestep = -1 s is out of range"), std::string::npos)
        << e.what();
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
#ifdef ODM_SANITIZED
    // Under the sanitizers (some 8 times slower, docs/design/0047) every fourth body; the
    // release suite loads and steps all 100.
    if (bodies % 4 != 1) continue;
#endif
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
    EXPECT_EQ(mo.flat_obs_size(), 30 * present + 11 * dof + 1410);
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

}  // namespace unimal_test
