// The ragdoll walker (bodies/ragdoll.xml): a MuJoCo stand-in for Unity ML-Agents' Walker, the
// paper's "walker" (docs/design/0072-ragdoll-walker.md has every constant and where it is from).
//
// Layout (the paper's table row): 16 limbs (body parts) x 15 features, 4 action slots per limb,
// 18 exteroceptive values; 243 observations and 39 actions, as ML-Agents' Walker has:
//   per limb: touching the ground; linear and angular velocity, and position relative to the
//   hips, in the walking frame; rotation relative to its parent (w, x, y, z); joint strength.
//   The hips and hands have no joint, so their last 5 features are masked (15 cells).
//   extero: |v_goal - v_avg|, v_avg and v_goal in the walking frame, the hips' and head's
//   forward turned onto the walking direction (shortest-arc quaternions), the target in the
//   walking frame.
//   actions: a target angle per hinge (26, scaled from [-1, 1] to the hinge's range) and a
//   strength per jointed limb (13, the PD torque's limit as a share of the motor's gear).
// The walking frame sits at the hips, yawed to face the target horizontally.
// Reward: (1 - (min(|v_avg - v_goal|, speed) / speed)^2)^2 * (head_forward . walk_dir + 1) / 2,
// with v_goal = speed * walk_dir; the target moves on when the hips come within reach of it.
// Forward process noise: horizontal pushes on the hips from the task's own seeded stream.
#pragma once

#include <mujoco/mujoco.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <numbers>
#include <span>
#include <string>

#include "odm_mujoco/task.hpp"

namespace odm::mujoco {

// Every constant the ragdoll task chose (docs/design/0072).
struct RagdollSettings {
  double walking_speed = 10;     // m/s, ML-Agents' Walker's target walking speed
  double pd_gain = 4;            // ctrl per rad of error: full torque at 0.25 rad
  double reach_radius = 1.0;     // m, hips-to-target horizontal distance that counts as reached
  double target_min = 3, target_max = 10;  // m, distance of a new target from the hips
  double push_rate = 0.05;       // chance per step that a push starts (when none is running)
  int push_steps = 3;            // steps a push lasts (3 x 0.06 s)
  double push_min = 50, push_max = 200;  // N, horizontal force on the hips
  double initial_strength = 0.5;  // strength observed before the first action (action 0)
  int frame_skip = 6;            // x 0.01 s = 0.06 s per step (ML-Agents: 5 x 1/75 s)
  Index max_steps = 1000;        // ML-Agents' 5000 physics steps at 5 per decision
};

class RagdollTask : public Task {
 public:
  static constexpr int kLimbs = 16, kFeatures = 15, kSlots = 4, kExtero = 18;

  explicit RagdollTask(RagdollSettings s = {}) : s_(s) {}

  int frame_skip() const override { return s_.frame_skip; }
  Index max_steps() const override { return s_.max_steps; }
  const RagdollSettings& settings() const { return s_; }

  env::Morphology morphology(const mjModel* m) override {
    const Limb* limbs = limb_table();
    floor_ = mj_name2id(m, mjOBJ_GEOM, "floor");
    if (floor_ < 0) throw ValueError("odm::mujoco: ragdoll: model has no geom 'floor'");
    if (m->njnt < 1 || m->jnt_type[0] != mjJNT_FREE)
      throw ValueError("odm::mujoco: ragdoll: model needs a free root joint first");
    for (int k = 0; k < kLimbs; ++k) {
      body_[k] = need(m, mjOBJ_BODY, limbs[k].body, "body");
      parent_body_[k] = limbs[k].parent < 0 ? 0 : -1;
      hinges_[k] = 0;
      for (int j = 0; j < 3 && limbs[k].joints[j] != nullptr; ++j) {
        const int jid = need(m, mjOBJ_JOINT, limbs[k].joints[j], "joint");
        if (m->jnt_type[jid] != mjJNT_HINGE || !m->jnt_limited[jid])
          throw ValueError(std::string("odm::mujoco: ragdoll: joint '") + limbs[k].joints[j] +
                           "' must be a limited hinge");
        if (m->jnt_bodyid[jid] != body_[k])
          throw ValueError(std::string("odm::mujoco: ragdoll: joint '") + limbs[k].joints[j] +
                           "' is not on body '" + limbs[k].body + "'");
        Hinge& h = hinge_[k][j];
        h.qpos = m->jnt_qposadr[jid];
        h.low = m->jnt_range[2 * jid];
        h.high = m->jnt_range[2 * jid + 1];
        h.actuator = need(m, mjOBJ_ACTUATOR, limbs[k].joints[j], "actuator");
        if (m->actuator_trntype[h.actuator] != mjTRN_JOINT || m->actuator_trnid[2 * h.actuator] != jid)
          throw ValueError(std::string("odm::mujoco: ragdoll: actuator '") + limbs[k].joints[j] +
                           "' does not drive joint '" + limbs[k].joints[j] + "'");
        ++hinges_[k];
      }
    }
    for (int k = 0; k < kLimbs; ++k)
      if (limbs[k].parent >= 0) parent_body_[k] = body_[limbs[k].parent];
    int hinges = 0;
    for (int k = 0; k < kLimbs; ++k) hinges += hinges_[k];
    if (hinges != m->nu || hinges != 26)
      throw ValueError("odm::mujoco: ragdoll: model has " + std::to_string(m->nu) +
                       " actuators, the ragdoll's 26 hinges each need one");

    env::Morphology mo;
    mo.name = "ragdoll";
    mo.joints = kLimbs;
    mo.obs_per_joint = kFeatures;
    mo.act_per_joint = kSlots;
    mo.extero = kExtero;
    mo.obs_mask = RowMatrix<bool>::Constant(kLimbs, kFeatures, true);
    mo.act_mask = RowMatrix<bool>::Constant(kLimbs, kSlots, false);
    for (int k = 0; k < kLimbs; ++k) {
      mo.joint_names.push_back(limbs[k].body);
      mo.parent.push_back(limbs[k].parent);
      if (hinges_[k] == 0)
        for (int f = 10; f < kFeatures; ++f) mo.obs_mask(k, f) = false;  // no joint: no rotation, strength
      for (int j = 0; j < hinges_[k]; ++j) mo.act_mask(k, j) = true;
      if (hinges_[k] > 0) mo.act_mask(k, 3) = true;
    }
    // Flat observation: ML-Agents' order, the 18 general values, then each limb's present features.
    for (int i = 0; i < kExtero; ++i) mo.flat_obs.push_back({env::FlatObsEntry::Source::extero, -1, i});
    for (int k = 0; k < kLimbs; ++k)
      for (int f = 0; f < kFeatures; ++f)
        if (mo.obs_mask(k, f)) mo.flat_obs.push_back({env::FlatObsEntry::Source::joint, k, f});
    // Flat action: ML-Agents' order, the target angles limb by limb, then the strengths.
    for (int k : kTargetOrder)
      for (int j = 0; j < hinges_[k]; ++j) mo.flat_action.push_back({k, j});
    for (int k : kStrengthOrder) mo.flat_action.push_back({k, 3});
    mo.action_low = Eigen::VectorXd::Constant(mo.flat_action_size(), -1.0);
    mo.action_high = Eigen::VectorXd::Constant(mo.flat_action_size(), 1.0);
    flat_action_ = mo.flat_action;
    flat_obs_ = mo.flat_obs;
    return mo;
  }

  void reset(const mjModel* m, mjData* d, Rng& rng) override {
    // A random heading, as ML-Agents turns the walker at every episode start.
    std::uniform_real_distribution<double> turn(0.0, 2 * std::numbers::pi);
    const double yaw = turn(rng);
    d->qpos[3] = std::cos(yaw / 2);
    d->qpos[4] = d->qpos[5] = 0;
    d->qpos[6] = std::sin(yaw / 2);
    noise_.seed(rng());  // the task's own stream: targets and pushes
    strength_.fill(s_.initial_strength);
    push_left_ = 0;
    push_ = {0, 0};
    place_target(d->qpos[0], d->qpos[1]);
    (void)m;
  }

  void before_step(const mjModel*, const mjData*, std::span<const double>) override {}

  // The action sets each hinge's target angle and each limb's strength; the torque itself is the
  // PD law of before_substep, at every physics step (as Unity's joint drives).
  void control(const mjModel* m, mjData* d, std::span<const double> action) override {
    const double* hips = d->xpos + 3 * body_[0];
    if (std::hypot(target_[0] - hips[0], target_[1] - hips[1]) < s_.reach_radius)
      place_target(hips[0], hips[1]);
    for (std::size_t i = 0; i < flat_action_.size(); ++i) {
      const auto [k, slot] = flat_action_[i];
      const double a = std::clamp(action[i], -1.0, 1.0);  // as MuJoCo's ctrlrange, Unity's Lerp
      if (slot == 3) {
        strength_[std::size_t(k)] = (a + 1) / 2;
      } else {
        Hinge& h = hinge_[k][slot];
        h.target = h.low + (a + 1) / 2 * (h.high - h.low);
      }
    }
    // Forward process noise: a push runs for push_steps steps, then a new one may start.
    if (push_left_ == 0) {
      std::uniform_real_distribution<double> u(0.0, 1.0);
      if (u(noise_) < s_.push_rate) {
        const double angle = 2 * std::numbers::pi * u(noise_);
        const double force = s_.push_min + (s_.push_max - s_.push_min) * u(noise_);
        push_ = {force * std::cos(angle), force * std::sin(angle)};
        push_left_ = s_.push_steps;
      }
    }
    double* f = d->xfrc_applied + 6 * body_[0];
    f[0] = push_left_ > 0 ? push_[0] : 0.0;
    f[1] = push_left_ > 0 ? push_[1] : 0.0;
    if (push_left_ > 0) --push_left_;
    before_substep(m, d);
  }

  void before_substep(const mjModel*, mjData* d) override {
    for (int k = 0; k < kLimbs; ++k)
      for (int j = 0; j < hinges_[k]; ++j) {
        const Hinge& h = hinge_[k][j];
        const double s = strength_[std::size_t(k)];
        d->ctrl[h.actuator] = std::clamp(s_.pd_gain * (h.target - d->qpos[h.qpos]), -s, s);
      }
  }

  void observe(const mjModel* m, const mjData* d, env::Observation& obs) const override {
    const Frame w = walking_frame(d);
    std::array<bool, kLimbs> ground{};
    touching_ground(m, d, ground);
    const double* hips = d->xpos + 3 * body_[0];
    double avg[3] = {0, 0, 0};
    double vel[6];
    for (int k = 0; k < kLimbs; ++k) {
      const int b = body_[k];
      mj_objectVelocity(m, d, mjOBJ_BODY, b, vel, 0);  // (angular, linear) at the COM, world axes
      for (int i = 0; i < 3; ++i) avg[i] += vel[3 + i] / kLimbs;
      auto row = obs.joints.row(k);
      row.setZero();
      row[0] = ground[std::size_t(k)] ? 1 : 0;
      w.to_local(vel + 3, &row[1]);
      w.to_local(vel, &row[4]);
      const double* p = d->xpos + 3 * b;
      const double rel[3] = {p[0] - hips[0], p[1] - hips[1], p[2] - hips[2]};
      w.to_local(rel, &row[7]);
      if (hinges_[k] > 0) {
        double inv[4], local[4];
        mju_negQuat(inv, d->xquat + 4 * parent_body_[k]);
        mju_mulQuat(local, inv, d->xquat + 4 * b);
        for (int i = 0; i < 4; ++i) row[10 + i] = local[i];
        row[14] = strength_[std::size_t(k)];
      }
    }
    const double goal[3] = {s_.walking_speed * w.forward[0], s_.walking_speed * w.forward[1], 0};
    Eigen::VectorXd& x = obs.extero;
    x[0] = std::sqrt(sq(goal[0] - avg[0]) + sq(goal[1] - avg[1]) + sq(goal[2] - avg[2]));
    w.to_local(avg, &x[1]);
    w.to_local(goal, &x[4]);
    from_to(forward_of(d, body_[0]), w.forward, &x[7]);
    from_to(forward_of(d, body_[3]), w.forward, &x[11]);
    const double to_target[3] = {target_[0] - hips[0], target_[1] - hips[1], -hips[2]};
    w.to_local(to_target, &x[15]);
    for (std::size_t i = 0; i < flat_obs_.size(); ++i) {
      const env::FlatObsEntry& e = flat_obs_[i];
      obs.flat[Index(i)] = e.source == env::FlatObsEntry::Source::joint ? obs.joints(e.joint, e.feature)
                                                                         : x[e.feature];
    }
  }

  double reward(const mjModel* m, const mjData* d, std::span<const double>) override {
    const Frame w = walking_frame(d);
    double avg[3] = {0, 0, 0}, vel[6];
    for (int k = 0; k < kLimbs; ++k) {
      mj_objectVelocity(m, d, mjOBJ_BODY, body_[k], vel, 0);
      for (int i = 0; i < 3; ++i) avg[i] += vel[3 + i] / kLimbs;
    }
    const double speed = s_.walking_speed;
    const double miss = std::min(std::sqrt(sq(avg[0] - speed * w.forward[0]) +
                                           sq(avg[1] - speed * w.forward[1]) + sq(avg[2])),
                                 speed);
    const double match = sq(1 - sq(miss / speed));
    const std::array<double, 3> head = forward_of(d, body_[3]);
    const double facing = (head[0] * w.forward[0] + head[1] * w.forward[1] + 1) / 2;
    return match * facing;
  }

  // A fall: any body part but the feet and shins touches the floor.
  bool terminated(const mjModel* m, const mjData* d) const override {
    std::array<bool, kLimbs> ground{};
    touching_ground(m, d, ground);
    for (int k = 0; k < kLimbs; ++k)
      if (ground[std::size_t(k)] && !limb_table()[k].may_touch_ground) return true;
    return false;
  }

  void save_state(io::StateWriter& w) const override {
    w.engine("ragdoll.noise", noise_);
    w.f64s("ragdoll.target", target_);
    w.f64s("ragdoll.strength", strength_);
    w.u64("ragdoll.push_left", std::uint64_t(push_left_));
    w.f64s("ragdoll.push", push_);
  }
  void load_state(io::StateReader& r) override {
    r.engine("ragdoll.noise", noise_);
    r.f64s("ragdoll.target", target_);
    r.f64s("ragdoll.strength", strength_);
    push_left_ = int(r.count("ragdoll.push_left", s_.push_steps));
    r.f64s("ragdoll.push", push_);
    for (double v : strength_)
      if (!(v >= 0 && v <= 1))
        throw ValueError(r.what() + ": field 'ragdoll.strength' holds " + std::to_string(v) +
                         ", outside [0, 1]");
    for (double v : target_)
      if (!std::isfinite(v))
        throw ValueError(r.what() + ": field 'ragdoll.target' is not finite");
    const double f = std::hypot(push_[0], push_[1]);
    if (!(f <= s_.push_max * (1 + 1e-12)))
      throw ValueError(r.what() + ": field 'ragdoll.push' is a force of " + std::to_string(f) +
                       " N, above push_max " + std::to_string(s_.push_max));
  }

  // For tests: where the target is, and the push now acting (zero when none).
  std::array<double, 2> target() const { return target_; }
  std::array<double, 2> push() const { return push_left_ > 0 ? push_ : std::array<double, 2>{0, 0}; }

 private:
  struct Limb {
    const char* body;
    int parent;                          // limb index, -1 for the hips
    std::array<const char*, 3> joints;   // hinges, nullptr past the last
    bool may_touch_ground;
  };
  // ML-Agents' Walker's body-part list, in its order.
  static const Limb* limb_table() {
    static constexpr Limb t[kLimbs] = {
        {"hips", -1, {nullptr, nullptr, nullptr}, false},
        {"chest", 2, {"chest_x", "chest_y", "chest_z"}, false},
        {"spine", 0, {"spine_x", "spine_y", "spine_z"}, false},
        {"head", 1, {"head_y", "head_z", nullptr}, false},
        {"thighL", 0, {"thighL_y", "thighL_x", nullptr}, false},
        {"shinL", 4, {"shinL_y", nullptr, nullptr}, true},
        {"footL", 5, {"footL_y", "footL_x", "footL_z"}, true},
        {"thighR", 0, {"thighR_y", "thighR_x", nullptr}, false},
        {"shinR", 7, {"shinR_y", nullptr, nullptr}, true},
        {"footR", 8, {"footR_y", "footR_x", "footR_z"}, true},
        {"armL", 1, {"armL_y", "armL_x", nullptr}, false},
        {"forearmL", 10, {"forearmL_y", nullptr, nullptr}, false},
        {"handL", 11, {nullptr, nullptr, nullptr}, false},
        {"armR", 1, {"armR_y", "armR_x", nullptr}, false},
        {"forearmR", 13, {"forearmR_y", nullptr, nullptr}, false},
        {"handR", 14, {nullptr, nullptr, nullptr}, false}};
    return t;
  }
  // ML-Agents' action order: target angles (chest, spine, thighs, shins, feet R then L, arms,
  // forearms, head), then strengths (chest, spine, head, left leg, right leg, left arm, right arm).
  static constexpr int kTargetOrder[13] = {1, 2, 4, 7, 5, 8, 9, 6, 10, 13, 11, 14, 3};
  static constexpr int kStrengthOrder[13] = {1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 13, 14};

  struct Hinge {
    int qpos = 0, actuator = 0;
    double low = 0, high = 0, target = 0;
  };
  // Horizontal heading toward the target; to_local is Unity's InverseTransformDirection.
  struct Frame {
    std::array<double, 3> forward;
    void to_local(const double* v, double* out) const {
      out[0] = forward[0] * v[0] + forward[1] * v[1];
      out[1] = -forward[1] * v[0] + forward[0] * v[1];
      out[2] = v[2];
    }
  };
  Frame walking_frame(const mjData* d) const {
    const double* hips = d->xpos + 3 * body_[0];
    const double dx = target_[0] - hips[0], dy = target_[1] - hips[1];
    const double n = std::hypot(dx, dy);
    if (n < 1e-9) return Frame{{1, 0, 0}};  // on the target itself: any heading
    return Frame{{dx / n, dy / n, 0}};
  }
  // The body's forward (its local +x) in world axes.
  static std::array<double, 3> forward_of(const mjData* d, int body) {
    const double* r = d->xmat + 9 * body;
    return {r[0], r[3], r[6]};
  }
  // Shortest-arc rotation taking unit a onto unit b, as (w, x, y, z).
  static void from_to(const std::array<double, 3>& a, const std::array<double, 3>& b, double* q) {
    const double dot = a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    double w = 1 + dot, x = a[1] * b[2] - a[2] * b[1], y = a[2] * b[0] - a[0] * b[2],
           z = a[0] * b[1] - a[1] * b[0];
    if (w < 1e-9) w = 0, x = 0, y = 0, z = 1;  // opposite: half a turn about the vertical
    const double n = std::sqrt(w * w + x * x + y * y + z * z);
    q[0] = w / n, q[1] = x / n, q[2] = y / n, q[3] = z / n;
  }
  void touching_ground(const mjModel* m, const mjData* d, std::array<bool, kLimbs>& out) const {
    for (int c = 0; c < d->ncon; ++c) {
      const mjContact& con = d->contact[c];
      const int other = con.geom1 == floor_ ? con.geom2 : con.geom2 == floor_ ? con.geom1 : -1;
      if (other < 0 || con.dist > 0) continue;  // within the margin but not touching
      const int b = m->geom_bodyid[other];
      for (int k = 0; k < kLimbs; ++k)
        if (body_[k] == b) out[std::size_t(k)] = true;
    }
  }
  void place_target(double x, double y) {
    std::uniform_real_distribution<double> u(0.0, 1.0);
    const double angle = 2 * std::numbers::pi * u(noise_);
    const double r = s_.target_min + (s_.target_max - s_.target_min) * u(noise_);
    target_ = {x + r * std::cos(angle), y + r * std::sin(angle)};
  }
  static int need(const mjModel* m, mjtObj type, const char* name, const char* what) {
    const int id = mj_name2id(m, type, name);
    if (id < 0)
      throw ValueError(std::string("odm::mujoco: ragdoll: model has no ") + what + " '" + name +
                       "'");
    return id;
  }
  static double sq(double v) { return v * v; }

  RagdollSettings s_;
  int floor_ = -1;
  std::array<int, kLimbs> body_{}, parent_body_{}, hinges_{};
  std::array<std::array<Hinge, 3>, kLimbs> hinge_{};
  std::vector<std::pair<Index, Index>> flat_action_;
  std::vector<env::FlatObsEntry> flat_obs_;
  // State across steps (saved in snapshots): the noise stream, the target, the strengths
  // (observed), and the push in progress.
  Rng noise_;
  std::array<double, 2> target_{};
  std::array<double, kLimbs> strength_{};
  int push_left_ = 0;
  std::array<double, 2> push_{};
};

}  // namespace odm::mujoco
