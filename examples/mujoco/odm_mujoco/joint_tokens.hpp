// Joint tokens: the per-joint units of a body, derived from any MJCF by walking its kinematic tree.
//
// A token is one body's actuated hinge/slide joints. A child body whose actuated joints continue
// its parent token's joint (same name stem once an axis suffix such as "_x" or a trailing number
// is removed, and axes orthogonal within about 6 degrees) joins that token: that is how MJCF
// writes a 2- or 3-DOF joint as a chain of hinges (Gymnasium's humanoid abdomen_z/abdomen_y on one
// body, abdomen_x on the next). Unactuated joints (hopper's rootx/rootz/rooty, reacher's target
// slides, free joints) belong to the root state, not to a token. docs/design/0016-joint-tokens.md.
#pragma once

#include <mujoco/mujoco.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <string>
#include <vector>

#include "odm/core/error.hpp"
#include "odm_mujoco/model.hpp"

namespace odm::mujoco {

struct JointToken {
  std::string name;         // the stem for a multi-joint token, else the joint's name
  int body = -1;            // the first body carrying the token's joints
  std::vector<int> joints;  // mjModel joint ids, in slot order
  int parent = -1;          // token of the nearest ancestor body with a token, or -1
};

struct JointTokens {
  std::vector<JointToken> tokens;
  std::vector<int> token_of_joint;  // per mjModel joint: token index, or -1 (root state)
  std::vector<int> slot_of_joint;   // per mjModel joint: slot within its token, or -1
  int max_joints = 0;               // the most joints any token has (m)
};

// "abdomen_x" -> "abdomen", "right_shoulder1" -> "right_shoulder", "hip_4" -> "hip".
inline std::string joint_stem(std::string name) {
  while (!name.empty() && std::isdigit(static_cast<unsigned char>(name.back()))) name.pop_back();
  if (name.size() >= 2 && name[name.size() - 2] == '_' &&
      (name.back() == 'x' || name.back() == 'y' || name.back() == 'z'))
    name.resize(name.size() - 2);
  while (!name.empty() && name.back() == '_') name.pop_back();
  return name;
}

namespace detail {
// Joint axes in the world frame at the reference pose (qpos0).
inline std::vector<double> world_axes(const mjModel* m) {
  DataPtr d(mj_makeData(m));
  if (!d)
    throw ValueError("odm::mujoco: mj_makeData failed for model '" + std::string(m->names) + "'");
  mj_kinematics(m, d.get());
  return std::vector<double>(d->xaxis, d->xaxis + 3 * m->njnt);
}
}  // namespace detail

// Throws ValueError naming the actuator when one does not drive a hinge or slide joint.
inline std::vector<int> actuated_joint_of_actuator(const mjModel* m) {
  std::vector<int> joint(std::size_t(m->nu), -1);
  for (int a = 0; a < m->nu; ++a) {
    const char* an = mj_id2name(m, mjOBJ_ACTUATOR, a);
    const std::string aname = an ? an : "actuator" + std::to_string(a);
    if (m->actuator_trntype[a] != mjTRN_JOINT)
      throw ValueError("odm::mujoco: actuator '" + aname +
                       "' does not drive a joint (tendon/site transmissions are not supported)");
    const int j = m->actuator_trnid[2 * a];
    if (m->jnt_type[j] != mjJNT_HINGE && m->jnt_type[j] != mjJNT_SLIDE)
      throw ValueError("odm::mujoco: actuator '" + aname + "' drives joint '" + joint_name(m, j) +
                       "', which is not a hinge or slide");
    for (int b = 0; b < a; ++b)
      if (joint[std::size_t(b)] == j)
        throw ValueError("odm::mujoco: actuators " + std::to_string(b) + " and '" + aname +
                         "' drive the same joint '" + joint_name(m, j) + "'");
    joint[std::size_t(a)] = j;
  }
  return joint;
}

inline JointTokens actuated_joint_tokens(const mjModel* m) {
  JointTokens out;
  out.token_of_joint.assign(std::size_t(m->njnt), -1);
  out.slot_of_joint.assign(std::size_t(m->njnt), -1);
  std::vector<bool> actuated(std::size_t(m->njnt), false);
  for (int j : actuated_joint_of_actuator(m)) actuated[std::size_t(j)] = true;
  const std::vector<double> axis = detail::world_axes(m);
  auto orthogonal = [&](int a, int b) {
    const double dot = axis[3 * a] * axis[3 * b] + axis[3 * a + 1] * axis[3 * b + 1] +
                       axis[3 * a + 2] * axis[3 * b + 2];
    return std::abs(dot) < 0.1;  // within about 6 degrees of orthogonal
  };
  std::vector<int> token_of_body(std::size_t(m->nbody), -1);
  // MuJoCo numbers bodies depth first, so a parent's id is smaller than its children's.
  for (int b = 1; b < m->nbody; ++b) {
    std::vector<int> joints;
    for (int j = 0; j < m->body_jntnum[b]; ++j) {
      const int jid = m->body_jntadr[b] + j;
      if (actuated[std::size_t(jid)]) joints.push_back(jid);
    }
    int ancestor = m->body_parentid[b];
    while (ancestor > 0 && token_of_body[std::size_t(ancestor)] < 0)
      ancestor = m->body_parentid[ancestor];
    const int up = ancestor > 0 ? token_of_body[std::size_t(ancestor)] : -1;
    if (joints.empty()) {
      continue;
    }
    const std::string stem = joint_stem(joint_name(m, joints[0]));
    bool join = up >= 0 && ancestor == m->body_parentid[b] &&
                joint_stem(joint_name(m, out.tokens[std::size_t(up)].joints[0])) == stem;
    if (join)
      for (int j : joints)
        for (int k : out.tokens[std::size_t(up)].joints) join = join && orthogonal(j, k);
    int t = up;
    if (!join) {
      t = int(out.tokens.size());
      out.tokens.push_back({joint_name(m, joints[0]), b, {}, up});
    }
    JointToken& token = out.tokens[std::size_t(t)];
    for (int j : joints) {
      out.token_of_joint[std::size_t(j)] = t;
      out.slot_of_joint[std::size_t(j)] = int(token.joints.size());
      token.joints.push_back(j);
    }
    if (token.joints.size() > 1) token.name = stem;
    token_of_body[std::size_t(b)] = t;
  }
  for (const JointToken& t : out.tokens)
    out.max_joints = std::max(out.max_joints, int(t.joints.size()));
  return out;
}

}  // namespace odm::mujoco
