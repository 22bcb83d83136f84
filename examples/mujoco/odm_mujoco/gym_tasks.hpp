// Gymnasium MuJoCo v4's tasks on our own bodies (examples/mujoco/bodies/*.xml): the same
// observation order, rewards, terminations, frame skips, episode limits and reset noise
// (docs/design/0017-gymnasium-v4-tasks.md lists the formulas and where they come from).
#pragma once

#include <mujoco/mujoco.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "odm_mujoco/mujoco_env.hpp"
#include "odm_mujoco/observation_layout.hpp"

namespace odm::mujoco {

inline int body_id(const mjModel* m, const char* name) {
  const int id = mj_name2id(m, mjOBJ_BODY, name);
  if (id < 0)
    throw ValueError("odm::mujoco: model '" + std::string(m->names) + "' has no body '" + name +
                     "'");
  return id;
}

// What every Gymnasium v4 task shares: a segment list for the observation, a frame skip, a limit,
// and uniform/normal reset noise on qpos and qvel.
class GymTask : public Task {
 public:
  struct Spec {
    std::string name;
    int frame_skip = 1;
    Index max_steps = 1000;
    double qpos_noise = 0;  // qpos += U(-s, s)
    double qvel_noise = 0;  // qvel += U(-s, s), or s * N(0, 1) when qvel_normal
    bool qvel_normal = false;
  };
  GymTask(Spec spec, std::function<std::vector<Segment>(const mjModel*)> segments)
      : spec_(std::move(spec)), segments_(std::move(segments)) {}

  int frame_skip() const override { return spec_.frame_skip; }
  Index max_steps() const override { return spec_.max_steps; }
  env::Morphology morphology(const mjModel* m) override {
    layout_ = ObservationLayout(m, segments_(m));
    env::Morphology mo = layout_.morphology(m, spec_.name);
    entries_ = mo.flat_obs;
    return mo;
  }
  void reset(const mjModel* m, mjData* d, Rng& rng) override {
    add_uniform(d->qpos, m->nq, spec_.qpos_noise, rng);
    if (spec_.qvel_normal)
      add_normal(d->qvel, m->nv, spec_.qvel_noise, rng);
    else
      add_uniform(d->qvel, m->nv, spec_.qvel_noise, rng);
  }
  void observe(const mjModel*, const mjData* d, env::Observation& obs) const override {
    layout_.compute(d, obs.flat);
    scatter(obs);
  }
  const ObservationLayout& layout() const { return layout_; }
  const Spec& spec() const { return spec_; }
  double dt(const mjModel* m) const { return m->opt.timestep * spec_.frame_skip; }

 protected:
  void scatter(env::Observation& obs) const {
    for (std::size_t i = 0; i < entries_.size(); ++i) {
      const env::FlatObsEntry& e = entries_[i];
      if (e.source == env::FlatObsEntry::Source::joint)
        obs.joints(e.joint, e.feature) = obs.flat[Index(i)];
      else
        obs.extero[e.feature] = obs.flat[Index(i)];
    }
  }
  Spec spec_;
  std::function<std::vector<Segment>(const mjModel*)> segments_;
  ObservationLayout layout_;
  std::vector<env::FlatObsEntry> entries_;  // Morphology::flat_obs, for the scatter
};

namespace detail {
// Gymnasium's common shape: forward velocity + healthy reward - weighted control cost. With
// terminate_when_unhealthy (the default) the healthy reward is paid on every step.
inline double forward_reward_and_costs(double dx, double dt, double healthy, double ctrl_weight,
                                       std::span<const double> a) {
  return dx / dt + healthy - ctrl_weight * squared_norm(a);
}
inline bool all_finite(const double* x, int n) {
  for (int i = 0; i < n; ++i)
    if (!std::isfinite(x[i])) return false;
  return true;
}
}  // namespace detail

// Hopper-v4 and Walker2d-v4: forward velocity of rootx + 1 - 1e-3 |a|^2.
class PlanarWalkerTask : public GymTask {
 public:
  struct Healthy {
    double z_low, z_high, angle_low, angle_high, state_bound;
  };
  PlanarWalkerTask(Spec spec, Healthy h)
      : GymTask(std::move(spec),
                [](const mjModel* m) {
                  return std::vector<Segment>{{Quantity::qpos, 1, m->nq},
                                              {Quantity::qvel, 0, m->nv, 10.0}};
                }),
        healthy_(h) {}
  void before_step(const mjModel*, const mjData* d, std::span<const double>) override {
    x_before_ = d->qpos[0];
  }
  double reward(const mjModel* m, const mjData* d, std::span<const double> a) override {
    return detail::forward_reward_and_costs(d->qpos[0] - x_before_, dt(m), 1.0, 1e-3, a);
  }
  bool terminated(const mjModel* m, const mjData* d) const override {
    const double z = d->qpos[1], angle = d->qpos[2];
    bool healthy = healthy_.z_low < z && z < healthy_.z_high && healthy_.angle_low < angle &&
                   angle < healthy_.angle_high;
    // Hopper also bounds state_vector()[2:] (qpos[2:], qvel) to (-100, 100).
    if (std::isfinite(healthy_.state_bound)) {
      for (int i = 2; i < m->nq; ++i)
        healthy = healthy && std::abs(d->qpos[i]) < healthy_.state_bound;
      for (int i = 0; i < m->nv; ++i)
        healthy = healthy && std::abs(d->qvel[i]) < healthy_.state_bound;
    }
    return !healthy;
  }

 private:
  Healthy healthy_;
  double x_before_ = 0;
};

// HalfCheetah-v4 and Swimmer-v4: forward velocity of rootx - w |a|^2, never terminate.
class ForwardTask : public GymTask {
 public:
  ForwardTask(Spec spec, int first_obs_qpos, double ctrl_weight)
      : GymTask(std::move(spec),
                [first_obs_qpos](const mjModel* m) {
                  return std::vector<Segment>{{Quantity::qpos, first_obs_qpos, m->nq},
                                              {Quantity::qvel, 0, m->nv}};
                }),
        ctrl_weight_(ctrl_weight) {}
  void before_step(const mjModel*, const mjData* d, std::span<const double>) override {
    x_before_ = d->qpos[0];
  }
  double reward(const mjModel* m, const mjData* d, std::span<const double> a) override {
    return detail::forward_reward_and_costs(d->qpos[0] - x_before_, dt(m), 0.0, ctrl_weight_, a);
  }
  bool terminated(const mjModel*, const mjData*) const override { return false; }

 private:
  double ctrl_weight_;
  double x_before_ = 0;
};

// Reacher-v4: -|fingertip - target| - |a|^2, computed before the action is simulated (as v4
// does); a goal uniform in the disk of radius 0.2 around the base (rejection sampling, as v4), set
// as the target's position; 50 steps.
class ReacherTask : public GymTask {
 public:
  ReacherTask()
      : GymTask({.name = "reacher", .frame_skip = 2, .max_steps = 50}, [](const mjModel* m) {
          return std::vector<Segment>{
              {Quantity::cos_qpos, 0, 2},
              {Quantity::sin_qpos, 0, 2},
              {Quantity::qpos, 2, m->nq},
              {Quantity::qvel, 0, 2},
              {Quantity::body_offset, body_id(m, "fingertip"), body_id(m, "target")}};
        }) {}
  env::Morphology morphology(const mjModel* m) override {
    if (m->nq != 4 || m->nv != 4)
      throw ValueError("odm::mujoco: reacher expects 2 arm joints and 2 target slides");
    fingertip_ = body_id(m, "fingertip");
    target_ = body_id(m, "target");
    return GymTask::morphology(m);
  }
  void reset(const mjModel* m, mjData* d, Rng& rng) override {
    add_uniform(d->qpos, m->nq, 0.1, rng);
    std::uniform_real_distribution<double> u(-0.2, 0.2);
    double gx, gy;
    do {
      gx = u(rng);
      gy = u(rng);
    } while (std::hypot(gx, gy) >= 0.2);
    // As Gymnasium: the goal is the slides' qpos, not an offset from qpos0. The slides' ref (0.1,
    // -0.1) equals the target body's rest position, so the target lands at the goal itself.
    d->qpos[2] = gx;
    d->qpos[3] = gy;
    add_uniform(d->qvel, m->nv, 0.005, rng);
    d->qvel[2] = d->qvel[3] = 0;
  }
  void before_step(const mjModel*, const mjData* d, std::span<const double> a) override {
    reward_ = -distance(d) - squared_norm(a);
  }
  double reward(const mjModel*, const mjData*, std::span<const double>) override { return reward_; }
  bool terminated(const mjModel*, const mjData*) const override { return false; }
  double distance(const mjData* d) const {
    const double* f = d->xpos + 3 * fingertip_;
    const double* t = d->xpos + 3 * target_;
    return std::sqrt((f[0] - t[0]) * (f[0] - t[0]) + (f[1] - t[1]) * (f[1] - t[1]) +
                     (f[2] - t[2]) * (f[2] - t[2]));
  }

 private:
  int fingertip_ = -1, target_ = -1;
  double reward_ = 0;
};

// Ant-v4. With contact forces (use_contact_forces=True, the paper's table): 111 observations
// (qpos[2:], qvel, clipped cfrc_ext of every body, world included, as v4 does) and reward torso x
// velocity + 1 - 0.5 |a|^2 - 5e-4 |cfrc|^2. Without (v4's default): 27 observations and no contact
// cost, which is what Ant-v3 on mujoco-py 2.x computed in effect (its cfrc_ext stayed zero, see
// docs/design/0037), so the published Ant-v3 PPO figures are comparable to this one.
class AntTask : public GymTask {
 public:
  explicit AntTask(bool contact_forces = true)
      : GymTask({.name = contact_forces ? "ant" : "ant_no_contact_forces",
                 .frame_skip = 5,
                 .max_steps = 1000,
                 .qpos_noise = 0.1,
                 .qvel_noise = 0.1,
                 .qvel_normal = true},
                [contact_forces](const mjModel* m) {
                  std::vector<Segment> s{{Quantity::qpos, 2, m->nq}, {Quantity::qvel, 0, m->nv}};
                  if (contact_forces) s.push_back({Quantity::cfrc_ext, 0, m->nbody, 1.0});
                  return s;
                }),
        contact_forces_(contact_forces) {}
  bool needs_contact_forces() const override { return contact_forces_; }
  env::Morphology morphology(const mjModel* m) override {
    torso_ = body_id(m, "torso");
    return GymTask::morphology(m);
  }
  void before_step(const mjModel*, const mjData* d, std::span<const double>) override {
    x_before_ = d->xpos[3 * torso_];
  }
  double reward(const mjModel* m, const mjData* d, std::span<const double> a) override {
    const double r = detail::forward_reward_and_costs(d->xpos[3 * torso_] - x_before_, dt(m), 1.0, 0.5, a);
    return contact_forces_ ? r - 5e-4 * contact_cost_sum(m, d) : r;
  }
  static double contact_cost_sum(const mjModel* m, const mjData* d) {
    double s = 0;
    for (int i = 0; i < 6 * m->nbody; ++i) {
      const double c = std::clamp(d->cfrc_ext[i], -1.0, 1.0);
      s += c * c;
    }
    return s;
  }
  bool terminated(const mjModel* m, const mjData* d) const override {
    const double z = d->qpos[2];
    const bool healthy = detail::all_finite(d->qpos, m->nq) && detail::all_finite(d->qvel, m->nv) &&
                         0.2 <= z && z <= 1.0;
    return !healthy;
  }

 private:
  bool contact_forces_;
  int torso_ = -1;
  double x_before_ = 0;
};

// Humanoid-v4 (walk: 1.25 v_com,x + 5 - 0.1 |a|^2, ends when z leaves (1, 2)) and
// HumanoidStandup-v4 (z / dt - 0.1 |a|^2 - min(5e-7 |cfrc|^2, 10) + 1, starts lying on its back,
// never ends). Observation: qpos[2:], qvel, cinert, cvel, qfrc_actuator, cfrc_ext = 376.
class HumanoidTask : public GymTask {
 public:
  enum class Goal { walk, standup };
  explicit HumanoidTask(Goal goal)
      : GymTask({.name = goal == Goal::walk ? "humanoid" : "humanoid_standup",
                 .frame_skip = 5,
                 .max_steps = 1000,
                 .qpos_noise = 1e-2,
                 .qvel_noise = 1e-2},
                [](const mjModel* m) {
                  return std::vector<Segment>{
                      {Quantity::qpos, 2, m->nq},          {Quantity::qvel, 0, m->nv},
                      {Quantity::cinert, 0, m->nbody},     {Quantity::cvel, 0, m->nbody},
                      {Quantity::qfrc_actuator, 0, m->nv}, {Quantity::cfrc_ext, 0, m->nbody}};
                }),
        goal_(goal) {}
  bool needs_contact_forces() const override { return true; }
  Goal goal() const { return goal_; }
  env::Morphology morphology(const mjModel* m) override {
    if (m->njnt < 1 || m->jnt_type[0] != mjJNT_FREE)
      throw ValueError("odm::mujoco: humanoid needs a free root joint first");
    return GymTask::morphology(m);
  }
  void reset(const mjModel* m, mjData* d, Rng& rng) override {
    if (goal_ == Goal::standup) {
      // Lying on its back: the torso's up axis turned to -x (face up), centre 0.105 above the
      // floor.
      const double h = std::sqrt(0.5);
      const double pose[7] = {0, 0, 0.105, h, 0, -h, 0};
      for (int i = 0; i < 7; ++i) d->qpos[i] = pose[i];
    }
    GymTask::reset(m, d, rng);
  }
  void before_step(const mjModel* m, const mjData* d, std::span<const double>) override {
    com_before_ = mass_center_x(m, d);
  }
  double reward(const mjModel* m, const mjData* d, std::span<const double> a) override {
    if (goal_ == Goal::walk)
      return 1.25 * (mass_center_x(m, d) - com_before_) / dt(m) + 5.0 - 0.1 * squared_norm(a);
    double impact = 0;
    for (int i = 0; i < 6 * m->nbody; ++i) impact += d->cfrc_ext[i] * d->cfrc_ext[i];
    return d->qpos[2] / dt(m) - 0.1 * squared_norm(a) - std::min(5e-7 * impact, 10.0) + 1.0;
  }
  bool terminated(const mjModel*, const mjData* d) const override {
    if (goal_ == Goal::standup) return false;
    const double z = d->qpos[2];
    return !(1.0 < z && z < 2.0);
  }
  static double mass_center_x(const mjModel* m, const mjData* d) {
    double mx = 0, mass = 0;
    for (int b = 0; b < m->nbody; ++b) {
      mx += m->body_mass[b] * d->xipos[3 * b];
      mass += m->body_mass[b];
    }
    return mx / mass;
  }

 private:
  Goal goal_;
  double com_before_ = 0;
};

}  // namespace odm::mujoco
