// Every physical constant of our Gymnasium bodies (examples/mujoco/bodies) against a table of the
// values in Gymnasium v4's asset files (Farama-Foundation/Gymnasium, gymnasium/envs/mujoco/assets:
// hopper.xml, walker2d.xml, half_cheetah.xml, ant.xml, swimmer.xml, reacher.xml, humanoid.xml),
// typed here from those files and read back from our compiled mjModel. A mismatch names the body,
// the element and the field.
//
// Masses are not in the files: they follow from the geoms, computed here by hand as
// density * (pi r^2 length + 4/3 pi r^3) per capsule and density * 4/3 pi r^3 per sphere with
// Gymnasium's sizes and densities (1000 unless the file says otherwise; ant 5; halfcheetah's
// total of 14, Gymnasium's density 660.8849500774735).
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <sstream>
#include <string>
#include <vector>

#include "odm_mujoco/bodies.hpp"

namespace {

using namespace odm::mujoco;

constexpr double kDeg = M_PI / 180;
constexpr double kInf = 1e300;  // "unlimited": the range is not checked

struct JointRow {
  const char* name;
  double armature, damping, stiffness;
  double lo = -kInf, hi = kInf;  // radians (hinges) or metres (slides); only when limited
};
struct ActuatorRow {
  const char* joint;
  double gear, ctrl_lo, ctrl_hi;
};
using Friction = std::array<double, 3>;
struct BodyTable {
  const char* task;
  double timestep;
  int integrator;
  std::vector<Friction> geom_friction;  // every geom, in the file's order (the floor first)
  std::vector<JointRow> joints;         // every joint, in the file's order
  std::vector<ActuatorRow> actuators;   // in the file's order
  std::vector<double> body_mass;        // every body after the world, in the file's order
};

const Friction kMjDefault = {1, 0.005, 0.0001};  // MuJoCo's default geom friction

std::vector<BodyTable> gymnasium_v4() {
  const Friction h9 = {0.9, 0.005, 0.0001};
  const Friction w7 = {0.7, 0.1, 0.1}, w9 = {0.9, 0.1, 0.1}, w19 = {1.9, 0.1, 0.1};
  const Friction c4 = {0.4, 0.1, 0.1}, a1 = {1, 0.5, 0.5}, r1 = {1, 0.1, 0.1};
  const JointRow root_slide_x = {"rootx", 0, 0, 0}, root_slide_z = {"rootz", 0, 0, 0},
                 root_hinge_y = {"rooty", 0, 0, 0};
  const double leg = 150 * kDeg, foot = 45 * kDeg;
  std::vector<BodyTable> t;
  t.push_back({"hopper",
               0.002,
               mjINT_RK4,
               {kMjDefault, h9, h9, h9, {2, 0.005, 0.0001}},
               {root_slide_x,
                root_slide_z,
                root_hinge_y,
                {"thigh_joint", 1, 1, 0, -leg, 0},
                {"leg_joint", 1, 1, 0, -leg, 0},
                {"foot_joint", 1, 1, 0, -foot, foot}},
               {{"thigh_joint", 200, -1, 1}, {"leg_joint", 200, -1, 1}, {"foot_joint", 200, -1, 1}},
               {3.6651914291880927, 4.0578905108868168, 2.7813566959781642, 5.3155747698739297}});
  t.push_back({"walker2d",
               0.002,
               mjINT_RK4,
               {w7, w9, w9, w9, w9, w9, w9, w19},  // the left foot's 1.9: Gymnasium's quirk
               {root_slide_x,
                root_slide_z,
                root_hinge_y,
                {"thigh_joint", 0.01, 0.1, 0, -leg, 0},
                {"leg_joint", 0.01, 0.1, 0, -leg, 0},
                {"foot_joint", 0.01, 0.1, 0, -foot, foot},
                {"thigh_left_joint", 0.01, 0.1, 0, -leg, 0},
                {"leg_left_joint", 0.01, 0.1, 0, -leg, 0},
                {"foot_left_joint", 0.01, 0.1, 0, -foot, foot}},
               {{"thigh_joint", 100, -1, 1},
                {"leg_joint", 100, -1, 1},
                {"foot_joint", 100, -1, 1},
                {"thigh_left_joint", 100, -1, 1},
                {"leg_left_joint", 100, -1, 1},
                {"foot_left_joint", 100, -1, 1}},
               {3.6651914291880927, 4.0578905108868168, 2.7813566959781642, 3.1667253948185112,
                4.0578905108868168, 2.7813566959781642, 3.1667253948185112}});
  t.push_back({"halfcheetah",
               0.01,
               mjINT_EULER,
               {c4, c4, c4, c4, c4, c4, c4, c4, c4},
               {root_slide_x,
                root_slide_z,
                root_hinge_y,
                {"bthigh", 0.1, 6, 240, -0.52, 1.05},
                {"bshin", 0.1, 4.5, 180, -0.785, 0.785},
                {"bfoot", 0.1, 3, 120, -0.4, 0.785},
                {"fthigh", 0.1, 4.5, 180, -1, 0.7},
                {"fshin", 0.1, 3, 120, -1.2, 0.87},
                {"ffoot", 0.1, 1.5, 60, -0.5, 0.5}},
               {{"bthigh", 120, -1, 1},
                {"bshin", 90, -1, 1},
                {"bfoot", 60, -1, 1},
                {"fthigh", 120, -1, 1},
                {"fshin", 60, -1, 1},
                {"ffoot", 30, -1, 1}},
               {6.2502092050209201, 1.5435146443514645, 1.5874476987447699, 1.0953974895397489,
                1.4380753138075315, 1.2008368200836819, 0.88451882845188279}});
  {
    const double aux = 0.039157753728466721, ankle = 0.067592204532680278;
    t.push_back(
        {"ant",
         0.01,
         mjINT_RK4,
         std::vector<Friction>(14, a1),
         {{"root", 0, 0, 0},
          {"hip_1", 1, 1, 0, -30 * kDeg, 30 * kDeg},
          {"ankle_1", 1, 1, 0, 30 * kDeg, 70 * kDeg},
          {"hip_2", 1, 1, 0, -30 * kDeg, 30 * kDeg},
          {"ankle_2", 1, 1, 0, -70 * kDeg, -30 * kDeg},
          {"hip_3", 1, 1, 0, -30 * kDeg, 30 * kDeg},
          {"ankle_3", 1, 1, 0, -70 * kDeg, -30 * kDeg},
          {"hip_4", 1, 1, 0, -30 * kDeg, 30 * kDeg},
          {"ankle_4", 1, 1, 0, 30 * kDeg, 70 * kDeg}},
         {{"hip_4", 150, -1, 1},
          {"ankle_4", 150, -1, 1},
          {"hip_1", 150, -1, 1},
          {"ankle_1", 150, -1, 1},
          {"hip_2", 150, -1, 1},
          {"ankle_2", 150, -1, 1},
          {"hip_3", 150, -1, 1},
          {"ankle_3", 150, -1, 1}},
         {0.3272492347489368, aux, aux, ankle, aux, aux, ankle, aux, aux, ankle, aux, aux, ankle}});
  }
  t.push_back({"swimmer",
               0.01,
               mjINT_RK4,
               {kMjDefault, kMjDefault, kMjDefault, kMjDefault},
               {{"slider1", 0.1, 0, 0},
                {"slider2", 0.1, 0, 0},
                {"free_body_rot", 0.1, 0, 0},
                {"motor1_rot", 0.1, 0, 0, -100 * kDeg, 100 * kDeg},
                {"motor2_rot", 0.1, 0, 0, -100 * kDeg, 100 * kDeg}},
               {{"motor1_rot", 150, -1, 1}, {"motor2_rot", 150, -1, 1}},
               {35.604716740684324, 35.604716740684324, 35.604716740684324}});
  t.push_back(
      {"reacher",
       0.01,
       mjINT_RK4,
       std::vector<Friction>(10, r1),
       {{"joint0", 1, 1, 0},
        {"joint1", 1, 1, 0, -3, 3},
        {"target_x", 0, 0, 0, -0.27, 0.27},
        {"target_y", 0, 0, 0, -0.27, 0.27}},
       {{"joint0", 200, -1, 1}, {"joint1", 200, -1, 1}},
       {0.035604716740684328, 0.035604716740684328, 0.0041887902047863914, 0.003053628059289278}});
  {
    const double thigh = 4.7517509288062412, shin = 2.755696167183642,
                 foot_mass = 1.7671458676442584;
    const double uarm = 1.6610804848382086, larm = 1.2295401928310803;
    std::vector<Friction> friction(18, kMjDefault);
    friction[0] = r1;  // the floor: friction="1 .1 .1"
    t.push_back({"humanoid",
                 0.003,
                 mjINT_RK4,
                 friction,
                 {{"root", 0, 0, 0},
                  {"abdomen_z", 0.02, 5, 20, -45 * kDeg, 45 * kDeg},
                  {"abdomen_y", 0.02, 5, 10, -75 * kDeg, 30 * kDeg},
                  {"abdomen_x", 0.02, 5, 10, -35 * kDeg, 35 * kDeg},
                  {"right_hip_x", 0.01, 5, 10, -25 * kDeg, 5 * kDeg},
                  {"right_hip_z", 0.01, 5, 10, -60 * kDeg, 35 * kDeg},
                  {"right_hip_y", 0.008, 5, 20, -110 * kDeg, 20 * kDeg},
                  {"right_knee", 0.006, 1, 0, -160 * kDeg, -2 * kDeg},
                  {"left_hip_x", 0.01, 5, 10, -25 * kDeg, 5 * kDeg},
                  {"left_hip_z", 0.01, 5, 10, -60 * kDeg, 35 * kDeg},
                  {"left_hip_y", 0.01, 5, 20, -110 * kDeg, 20 * kDeg},
                  {"left_knee", 0.006, 1, 1, -160 * kDeg, -2 * kDeg},
                  {"right_shoulder1", 0.0068, 1, 1, -85 * kDeg, 60 * kDeg},
                  {"right_shoulder2", 0.0051, 1, 1, -85 * kDeg, 60 * kDeg},
                  {"right_elbow", 0.0028, 1, 0, -90 * kDeg, 50 * kDeg},
                  {"left_shoulder1", 0.0068, 1, 1, -60 * kDeg, 85 * kDeg},
                  {"left_shoulder2", 0.0051, 1, 1, -60 * kDeg, 85 * kDeg},
                  {"left_elbow", 0.0028, 1, 0, -90 * kDeg, 50 * kDeg}},
                 {{"abdomen_y", 100, -0.4, 0.4},
                  {"abdomen_z", 100, -0.4, 0.4},
                  {"abdomen_x", 100, -0.4, 0.4},
                  {"right_hip_x", 100, -0.4, 0.4},
                  {"right_hip_z", 100, -0.4, 0.4},
                  {"right_hip_y", 300, -0.4, 0.4},
                  {"right_knee", 200, -0.4, 0.4},
                  {"left_hip_x", 100, -0.4, 0.4},
                  {"left_hip_z", 100, -0.4, 0.4},
                  {"left_hip_y", 300, -0.4, 0.4},
                  {"left_knee", 200, -0.4, 0.4},
                  {"right_shoulder1", 25, -0.4, 0.4},
                  {"right_shoulder2", 25, -0.4, 0.4},
                  {"right_elbow", 25, -0.4, 0.4},
                  {"left_shoulder1", 25, -0.4, 0.4},
                  {"left_shoulder2", 25, -0.4, 0.4},
                  {"left_elbow", 25, -0.4, 0.4}},
                 {8.9074623704782603, 2.2619467105846507, 6.616194128460104, thigh, shin, foot_mass,
                  thigh, shin, foot_mass, uarm, larm, uarm, larm}});
  }
  return t;
}

std::string str(const char* p) { return p ? p : ""; }

// Every entry of `want` that the compiled model does not have, one line each.
std::vector<std::string> differences(const BodyTable& want, const mjModel* m) {
  std::vector<std::string> out;
  auto differ = [&](const std::string& what, double got, double expected, double tol = 0) {
    if (!(std::abs(got - expected) <= tol * std::max(1.0, std::abs(expected)))) {
      std::ostringstream s;
      s.precision(17);
      s << what << ": ours " << got << ", Gymnasium's " << expected;
      out.push_back(s.str());
    }
  };
  differ("option timestep", m->opt.timestep, want.timestep);
  differ("option integrator", m->opt.integrator, want.integrator);
  differ("geom count", m->ngeom, double(want.geom_friction.size()));
  for (int g = 0; g < std::min<int>(m->ngeom, int(want.geom_friction.size())); ++g)
    for (int i = 0; i < 3; ++i)
      differ("geom " + std::to_string(g) + " '" + str(mj_id2name(m, mjOBJ_GEOM, g)) +
                 "' friction[" + std::to_string(i) + "]",
             m->geom_friction[3 * g + i], want.geom_friction[std::size_t(g)][std::size_t(i)]);
  differ("joint count", m->njnt, double(want.joints.size()));
  for (std::size_t j = 0; j < want.joints.size() && int(j) < m->njnt; ++j) {
    const JointRow& r = want.joints[j];
    const std::string name = str(mj_id2name(m, mjOBJ_JOINT, int(j)));
    const std::string at = "joint " + std::to_string(j) + " '" + name + "'";
    if (name != r.name)
      out.push_back(at + ": Gymnasium's joint " + std::to_string(j) + " is '" + r.name + "'");
    const int dof = m->jnt_dofadr[j];
    const int ndof = m->jnt_type[j] == mjJNT_FREE ? 6 : m->jnt_type[j] == mjJNT_BALL ? 3 : 1;
    for (int k = 0; k < ndof; ++k) {
      differ(at + " armature", m->dof_armature[dof + k], r.armature);
      differ(at + " damping", m->dof_damping[dof + k], r.damping);
    }
    differ(at + " stiffness", m->jnt_stiffness[j], r.stiffness);
    const bool limited = r.lo > -kInf;
    differ(at + " limited", m->jnt_limited[j], limited);
    if (limited) {
      differ(at + " range low", m->jnt_range[2 * j], r.lo, 1e-15);
      differ(at + " range high", m->jnt_range[2 * j + 1], r.hi, 1e-15);
    }
  }
  differ("actuator count", m->nu, double(want.actuators.size()));
  for (std::size_t a = 0; a < want.actuators.size() && int(a) < m->nu; ++a) {
    const ActuatorRow& r = want.actuators[a];
    const std::string at = "actuator " + std::to_string(a);
    const char* joint = mj_id2name(m, mjOBJ_JOINT, m->actuator_trnid[2 * a]);
    if (str(joint) != r.joint)
      out.push_back(at + ": drives '" + str(joint) + "', Gymnasium's '" + r.joint + "'");
    differ(at + " gear", m->actuator_gear[6 * a], r.gear);
    for (int i = 1; i < 6; ++i)
      differ(at + " gear[" + std::to_string(i) + "]", m->actuator_gear[6 * a + i], 0);
    differ(at + " ctrllimited", m->actuator_ctrllimited[a], 1);
    differ(at + " ctrlrange low", m->actuator_ctrlrange[2 * a], r.ctrl_lo);
    differ(at + " ctrlrange high", m->actuator_ctrlrange[2 * a + 1], r.ctrl_hi);
  }
  differ("body count", m->nbody - 1, double(want.body_mass.size()));
  for (std::size_t b = 0; b < want.body_mass.size() && int(b) + 1 < m->nbody; ++b)
    differ("body " + std::to_string(b + 1) + " '" + body_name(m, int(b) + 1) + "' mass",
           m->body_mass[b + 1], want.body_mass[b], 1e-12);
  return out;
}

TEST(GymBodies, EveryConstantIsGymnasiumV4s) {
  for (const BodyTable& want : gymnasium_v4()) {
    SCOPED_TRACE(want.task);
    MujocoEnv env = make_gym_env(want.task);
    const std::vector<std::string> diff = differences(want, env.model());
    std::string all;
    for (const std::string& d : diff) all += "\n  " + d;
    EXPECT_TRUE(diff.empty()) << want.task << " differs from Gymnasium v4 in " << diff.size()
                              << " entries:" << all;
  }
}

TEST(GymBodies, FluidAndSolverSettingsAreGymnasiumV4s) {
  {
    MujocoEnv env = make_gym_env("swimmer");
    EXPECT_EQ(env.model()->opt.density, 4000);
    EXPECT_EQ(env.model()->opt.viscosity, 0.1);
  }
  {
    // Gym's humanoid.xml (which Gymnasium v4 ships): PGS, 50 iterations.
    MujocoEnv env = make_gym_env("humanoid");
    EXPECT_EQ(env.model()->opt.solver, mjSOL_PGS);
    EXPECT_EQ(env.model()->opt.iterations, 50);
  }
  {
    // Reacher's target slides: ref 0.1 and -0.1 (qpos0), on a body at (0.1, -0.1).
    MujocoEnv env = make_gym_env("reacher");
    EXPECT_EQ(env.model()->qpos0[2], 0.1);
    EXPECT_EQ(env.model()->qpos0[3], -0.1);
  }
}

// The table catches a changed constant and names it: the walker with the left foot's friction
// as our old file had it (0.9).
TEST(GymBodies, ADifferenceIsNamed) {
  MujocoEnv env = make_gym_env("walker2d");
  mjModel* m = mj_copyModel(nullptr, env.model());
  const int foot = mj_name2id(m, mjOBJ_GEOM, "foot_left_geom");
  m->geom_friction[3 * foot] = 0.9;
  BodyTable walker;
  for (const BodyTable& t : gymnasium_v4())
    if (std::string(t.task) == "walker2d") walker = t;
  const std::vector<std::string> diff = differences(walker, m);
  mj_deleteModel(m);
  ASSERT_EQ(diff.size(), 1u);
  EXPECT_NE(diff[0].find("geom 7 'foot_left_geom' friction[0]: ours 0.9"), std::string::npos)
      << diff[0];
}

}  // namespace
