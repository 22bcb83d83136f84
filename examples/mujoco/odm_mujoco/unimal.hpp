// Unimal bodies (MetaMorph's Unimal-100 MJCF) on flat-terrain locomotion.
//
// The file holds only the body, so a floor is added to <worldbody> before loading. Every body
// (torso/0 and each limb/N) is one token with MetaMorph's 52 features: a 30-value limb part and
// two 11-value joint slots, slot 0 for limbx/N and slot 1 for limby/N (the joint names decide the
// slot). Bodies are padded to 12 tokens (24 action slots) with masks; the flat observation and
// action hold the present cells only, in token order (docs/design/0018-unimal.md).
// Reward: torso x velocity; terminated when the torso falls below half its start height;
// 1000 steps of 4 x the file's timestep (0.005 s).
#pragma once

#include <mujoco/mujoco.h>

#include <cmath>
#include <filesystem>
#include <functional>
#include <regex>
#include <string>
#include <vector>

#include "odm_mujoco/mujoco_env.hpp"

namespace odm::mujoco {

constexpr Index kUnimalMaxLimbs = 12;
constexpr Index kUnimalLimbFeatures = 30;
constexpr Index kUnimalJointFeatures = 11;
constexpr Index kUnimalFeatures = kUnimalLimbFeatures + 2 * kUnimalJointFeatures;  // 52

// The MJCF text with a flat floor added as the first geom of <worldbody>.
inline std::string with_flat_floor(std::string xml, const std::string& name) {
  const std::size_t at = xml.find("<worldbody>");
  if (at == std::string::npos)
    throw ValueError("odm::mujoco: unimal '" + name + "' has no <worldbody> element");
  xml.insert(at + 11,
             "\n    <geom name=\"floor\" type=\"plane\" pos=\"0 0 0\" size=\"50 50 1\" "
             "condim=\"3\" friction=\"1 0.1 0.1\" rgba=\"0.8 0.9 0.8 1\"/>");
  return xml;
}

// Unimal files ask for njmax="2000", for which MuJoCo 2.2.2 sizes each mjData at over 160 MB
// (a 20M-double stack) and takes 0.3 s to make it. On flat terrain the 100 bodies use at most 75
// constraint rows (100k random steps), so we lower njmax to `cap`; should a run ever need more,
// MuJoCo's constraint-full warning ends that episode flagged `diverged` (mujoco_env.hpp).
inline std::string cap_constraint_rows(std::string xml, int cap = 500) {
  static const std::regex njmax("njmax\\s*=\\s*\"([0-9]+)\"");
  std::smatch m;
  if (std::regex_search(xml, m, njmax) && std::stol(m[1]) > cap)
    xml.replace(std::size_t(m.position(0)), std::size_t(m.length(0)),
                "njmax=\"" + std::to_string(cap) + "\"");
  return xml;
}

inline ModelPtr load_unimal_model(const std::filesystem::path& file) {
  install_handlers();
  if (!std::filesystem::is_regular_file(file))
    throw ValueError("odm::mujoco: cannot load unimal '" + file.string() + "': no such file");
  return load_model_from_string(
      cap_constraint_rows(with_flat_floor(read_text_file(file), file.string())), file.string());
}

class UnimalTask : public Task {
 public:
  explicit UnimalTask(std::string name, int frame_skip = 4, Index max_steps = 1000)
      : name_(std::move(name)), frame_skip_(frame_skip), max_steps_(max_steps) {}

  int frame_skip() const override { return frame_skip_; }
  Index max_steps() const override { return max_steps_; }

  env::Morphology morphology(const mjModel* m) override {
    auto fail = [&](const std::string& what) {
      throw ValueError("odm::mujoco: unimal '" + name_ + "': " + what);
    };
    limbs_ = m->nbody - 1;
    if (limbs_ < 1) fail("has no body");
    if (limbs_ > kUnimalMaxLimbs)
      fail("has " + std::to_string(limbs_) + " bodies, more than " +
           std::to_string(kUnimalMaxLimbs));
    torso_ = 1;
    joint_slot_.assign(std::size_t(limbs_) * 2, -1);
    gear_of_joint_.assign(std::size_t(m->njnt), 0.0);
    for (int b = 1; b < m->nbody; ++b) {
      if (m->body_geomnum[b] < 1) fail("body '" + body_name(m, b) + "' has no geom");
      for (int j = m->body_jntadr[b]; j < m->body_jntadr[b] + m->body_jntnum[b]; ++j) {
        if (m->jnt_type[j] == mjJNT_FREE && b == torso_) continue;
        const std::string jn = joint_name(m, j);
        const int slot = jn.rfind("limbx/", 0) == 0 ? 0 : jn.rfind("limby/", 0) == 0 ? 1 : -1;
        if (m->jnt_type[j] != mjJNT_HINGE || slot < 0)
          fail("joint '" + jn + "' is not a hinge named limbx/N or limby/N");
        int& cell = joint_slot_[std::size_t(2 * (b - 1) + slot)];
        if (cell >= 0)
          fail("body '" + body_name(m, b) + "' has two " + jn.substr(0, 5) + " joints");
        cell = j;
      }
    }
    env::Morphology mo;
    mo.name = name_;
    mo.joints = kUnimalMaxLimbs;
    mo.obs_per_joint = kUnimalFeatures;
    mo.act_per_joint = 2;
    mo.extero = 0;
    mo.obs_mask.setConstant(mo.joints, mo.obs_per_joint, false);
    mo.act_mask.setConstant(mo.joints, 2, false);
    for (Index k = 0; k < kUnimalMaxLimbs; ++k) {
      if (k < limbs_) {
        const int b = int(k) + 1;
        mo.parent.push_back(m->body_parentid[b] > 0 ? Index(m->body_parentid[b] - 1) : -1);
        mo.joint_names.push_back(body_name(m, b));
        mo.obs_mask.row(k).head(kUnimalLimbFeatures).setConstant(true);
        for (int s = 0; s < 2; ++s)
          if (joint_slot_[std::size_t(2 * k + s)] >= 0)
            mo.obs_mask.row(k)
                .segment(kUnimalLimbFeatures + s * kUnimalJointFeatures, kUnimalJointFeatures)
                .setConstant(true);
      } else {
        mo.parent.push_back(-1);
        mo.joint_names.push_back("padding/" + std::to_string(k));
      }
    }
    for (Index k = 0; k < mo.joints; ++k)
      for (Index c = 0; c < mo.obs_per_joint; ++c)
        if (mo.obs_mask(k, c)) mo.flat_obs.push_back({env::FlatObsEntry::Source::joint, k, c});
    mo.action_low.resize(m->nu);
    mo.action_high.resize(m->nu);
    for (int a = 0; a < m->nu; ++a) {
      const int j = m->actuator_trntype[a] == mjTRN_JOINT ? m->actuator_trnid[2 * a] : -1;
      int token = -1, slot = -1;
      for (Index k = 0; k < limbs_ && token < 0; ++k)
        for (int s = 0; s < 2; ++s)
          if (j >= 0 && joint_slot_[std::size_t(2 * k + s)] == j) token = int(k), slot = s;
      const char* an = mj_id2name(m, mjOBJ_ACTUATOR, a);
      if (token < 0)
        fail("actuator '" + std::string(an ? an : "?") + "' does not drive a limb joint");
      if (mo.act_mask(token, slot)) fail("two actuators drive joint '" + joint_name(m, j) + "'");
      mo.act_mask(token, slot) = true;
      mo.flat_action.emplace_back(token, slot);
      gear_of_joint_[std::size_t(j)] = m->actuator_gear[6 * a];
      const double inf = std::numeric_limits<double>::infinity();
      mo.action_low[a] = m->actuator_ctrllimited[a] ? m->actuator_ctrlrange[2 * a] : -inf;
      mo.action_high[a] = m->actuator_ctrllimited[a] ? m->actuator_ctrlrange[2 * a + 1] : inf;
    }
    mo.validate();
    entries_ = mo.flat_obs;
    return mo;
  }

  void reset(const mjModel* m, mjData* d, Rng& rng) override {
    // Our choice (MetaMorph's is not in the facts): hinge angles and all velocities += U(-0.1,
    // 0.1).
    std::uniform_real_distribution<double> u(-0.1, 0.1);
    for (int j = 0; j < m->njnt; ++j)
      if (m->jnt_type[j] == mjJNT_HINGE) d->qpos[m->jnt_qposadr[j]] += u(rng);
    add_uniform(d->qvel, m->nv, 0.1, rng);
    mj_kinematics(m, d);
    start_height_ = d->xpos[3 * torso_ + 2];
  }

  void observe(const mjModel* m, const mjData* d, env::Observation& obs) const override {
    const double* torso = d->xpos + 3 * torso_;
    for (Index k = 0; k < limbs_; ++k) {
      const int b = int(k) + 1;
      double* f = obs.joints.row(k).data();
      for (int i = 0; i < 3; ++i) f[i] = d->xpos[3 * b + i] - torso[i];
      double vel[6];  // angular then linear, world frame
      mj_objectVelocity(m, d, mjOBJ_BODY, b, vel, 0);
      for (int i = 0; i < 3; ++i) f[3 + i] = vel[3 + i], f[6 + i] = vel[i];
      for (int i = 0; i < 4; ++i) f[9 + i] = d->xquat[4 * b + i];
      for (int i = 0; i < 3; ++i)
        f[13 + i] = m->body_pos[3 * b + i], f[16 + i] = m->body_ipos[3 * b + i];
      for (int i = 0; i < 4; ++i) f[19 + i] = m->body_iquat[4 * b + i];
      const int g = m->body_geomadr[b];
      for (int i = 0; i < 4; ++i) f[23 + i] = m->geom_quat[4 * g + i];
      f[27] = m->body_mass[b];
      f[28] = m->geom_size[3 * g];
      f[29] = m->geom_size[3 * g + 1];
      for (int s = 0; s < 2; ++s) {
        double* jf = f + kUnimalLimbFeatures + s * kUnimalJointFeatures;
        const int j = joint_slot_[std::size_t(2 * k + s)];
        if (j < 0) {
          for (Index i = 0; i < kUnimalJointFeatures; ++i) jf[i] = 0;
          continue;
        }
        const double lo = m->jnt_range[2 * j], hi = m->jnt_range[2 * j + 1];
        const double q = d->qpos[m->jnt_qposadr[j]];
        jf[0] = hi > lo ? (q - lo) / (hi - lo) : 0.0;
        jf[1] = d->qvel[m->jnt_dofadr[j]];
        for (int i = 0; i < 3; ++i) jf[2 + i] = m->jnt_pos[3 * j + i];
        jf[5] = lo;
        jf[6] = hi;
        for (int i = 0; i < 3; ++i) jf[7 + i] = m->jnt_axis[3 * j + i];
        jf[10] = gear_of_joint_[std::size_t(j)];
      }
    }
    for (std::size_t i = 0; i < entries_.size(); ++i)
      obs.flat[Index(i)] = obs.joints(entries_[i].joint, entries_[i].feature);
  }

  void before_step(const mjModel*, const mjData* d, std::span<const double>) override {
    x_before_ = d->xpos[3 * torso_];
  }
  double reward(const mjModel* m, const mjData* d, std::span<const double>) override {
    return (d->xpos[3 * torso_] - x_before_) / (m->opt.timestep * frame_skip_);
  }
  bool terminated(const mjModel*, const mjData* d) const override {
    return d->xpos[3 * torso_ + 2] < 0.5 * start_height_;
  }
  void save_state(io::StateWriter& w) const override { w.f64("unimal.start_height", start_height_); }
  void load_state(io::StateReader& r) override { start_height_ = r.f64("unimal.start_height"); }
  double start_height() const { return start_height_; }
  Index limbs() const { return limbs_; }

 private:
  std::string name_;
  int frame_skip_;
  Index max_steps_;
  Index limbs_ = 0;
  int torso_ = 1;
  std::vector<int> joint_slot_;        // per (limb, slot): mjModel joint id or -1
  std::vector<double> gear_of_joint_;  // per mjModel joint
  std::vector<env::FlatObsEntry> entries_;
  double start_height_ = 0;
  double x_before_ = 0;
};

inline MujocoEnv make_unimal_env(const std::filesystem::path& file) {
  return MujocoEnv(load_unimal_model(file), std::make_unique<UnimalTask>(file.stem().string()));
}

inline std::function<MujocoEnv(Index)> unimal_env_factory(const std::filesystem::path& file) {
  ModelPtr model = load_unimal_model(file);
  const std::string name = file.stem().string();
  return [model, name](Index) { return MujocoEnv(model, std::make_unique<UnimalTask>(name)); };
}

}  // namespace odm::mujoco
