// PlanarReacher: an N-link planar arm whose fingertip must reach a target, in pure C++.
//
// It exists so that everything above the simulator (vector environment, wrappers, PPO, the ODM
// model) can be tested and trained without MuJoCo, on a body with a real per-joint morphology.
// It follows Gymnasium's Reacher (reward -|fingertip - target| - c |a|^2, no termination, frame
// skip 2 x 0.01 s; the time limit is TimeLimit's job), generalised to N = 2..8 links, with N = 2
// giving the paper's reacher layout (K 2, n 3, m 1, x 5, n_s 11, n_a 2). One difference: the
// distance is measured after the step (Gymnasium measures it before), so a reward describes the
// state the action led to.
//
// Per joint k (n = 3): cos q_k, sin q_k, qvel_k (q_k relative to the previous link).
// Exteroception (x = 5): target x, y, then fingertip - target x, y, z (z is 0: the arm is planar).
// Flat order, as Gymnasium's Reacher: cos q, sin q, target xy, qvel, fingertip - target xyz.
//
// Dynamics (deliberately simple: the body tests the stack, not physics): each joint is a damped
// rotor, I qacc = gear u - damping qvel (u the action clamped to [-1, 1], as MuJoCo clamps ctrl),
// integrated by semi-implicit Euler at `timestep`, `frame_skip` substeps per step. Joint 0 is
// unlimited; the others stop inelastically at +-joint_limit.
//
// The masked variant (`passive_wrist`) makes the last joint unactuated and without a velocity
// sensor: a spring pulls it back to 0, so its act-mask cell and qvel obs-mask cell are false.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <numbers>
#include <random>
#include <span>
#include <string>

#include "odm/env/environment.hpp"
#include "odm/env/snapshot.hpp"

namespace odm::env {

struct PlanarReacherConfig {
  Index links = 2;              // N, 2..8
  bool passive_wrist = false;   // the masked variant: last joint unactuated, spring-loaded, no qvel
  double total_length = 0.21;   // reach of the straight arm (Gymnasium's links: 0.1 + 0.11)
  double target_radius = 0.2;   // targets are uniform in this disc around the base
  double timestep = 0.01;       // seconds per substep
  int frame_skip = 2;           // substeps per step
  double inertia = 0.1;         // per joint: a time constant inertia / damping of 5 steps
  double gear = 20.0;           // torque at |u| = 1
  double damping = 1.0;         // |qvel| settles at gear / damping |u| = 20 |u| rad/s, so small
                                // actions reach the target in a few steps, as in Gymnasium's
  double joint_limit = 3.0;     // |q_k| for k >= 1 (Gymnasium: joint1 +-3 rad)
  double wrist_stiffness = 10;  // spring of the passive wrist
  double control_cost = 1.0;    // c in the reward
  double success_radius = 0;    // > 0: terminated once the fingertip is this close (off by default)
  double reset_noise = 0.1;     // initial q_k ~ U(+-noise), qvel ~ U(+-0.05 noise)
};

class PlanarReacher {
 public:
  PlanarReacher() : PlanarReacher(PlanarReacherConfig{}) {}
  explicit PlanarReacher(PlanarReacherConfig config) : cfg_(config) {
    const std::string who = "odm::env::PlanarReacher: ";
    if (cfg_.links < 2 || cfg_.links > 8)
      throw ValueError(who + "links must be in 2..8, got " + std::to_string(cfg_.links));
    if (cfg_.frame_skip < 1) throw ValueError(who + "frame_skip must be at least 1");
    if (!(cfg_.timestep > 0) || !(cfg_.inertia > 0) || !(cfg_.total_length > 0) ||
        !(cfg_.target_radius >= 0) || !(cfg_.damping >= 0) || !(cfg_.joint_limit > 0) ||
        !(cfg_.control_cost >= 0) || !(cfg_.wrist_stiffness >= 0) || !(cfg_.reset_noise >= 0))
      throw ValueError(who + "timestep, inertia, total_length and joint_limit must be positive, "
                             "the other constants non-negative");
    build_morphology();
    const Index K = cfg_.links;
    q_.setZero(K);
    qvel_.setZero(K);
    torque_.setZero(K);
    link_length_ = cfg_.total_length / double(K);
    step_.observation.resize(morph_);
  }

  const Morphology& morphology() const { return morph_; }
  const PlanarReacherConfig& config() const { return cfg_; }

  const Observation& reset(std::uint64_t seed) {
    rng_.seed(seed);
    const Index K = cfg_.links;
    for (Index k = 0; k < K; ++k) {
      const bool wrist = passive(k);
      q_[k] = uniform(wrist ? 0.5 : cfg_.reset_noise);
      qvel_[k] = uniform(0.05 * cfg_.reset_noise);
    }
    // Rejection sampling gives a uniform point in the disc (Gymnasium's Reacher does the same).
    do {
      target_ = {uniform(cfg_.target_radius), uniform(cfg_.target_radius)};
    } while (target_.norm() > cfg_.target_radius);
    started_ = true;
    ended_ = false;
    observe();
    return step_.observation;
  }

  const Step& step(std::span<const double> action) {
    check_action(morph_, action);
    if (!started_) throw UsageError("odm::env::PlanarReacher::step: call reset() first");
    if (ended_)
      throw UsageError("odm::env::PlanarReacher::step: the episode has terminated; call reset()");
    const Index K = cfg_.links;
    double control = 0;
    torque_.setZero();
    for (Index i = 0; i < morph_.flat_action_size(); ++i) {
      const double a = action[std::size_t(i)];
      control += a * a;
      const Index k = morph_.flat_action[std::size_t(i)].first;
      torque_[k] = cfg_.gear * std::clamp(a, -1.0, 1.0);
    }
    for (int s = 0; s < cfg_.frame_skip; ++s) {
      for (Index k = 0; k < K; ++k) {
        double tau = torque_[k] - cfg_.damping * qvel_[k];
        if (passive(k)) tau -= cfg_.wrist_stiffness * q_[k];
        qvel_[k] += cfg_.timestep * tau / cfg_.inertia;
        q_[k] += cfg_.timestep * qvel_[k];
        if (k == 0) {
          q_[0] = std::remainder(q_[0], 2 * std::numbers::pi);  // unlimited: keep it bounded
        } else if (q_[k] > cfg_.joint_limit) {
          q_[k] = cfg_.joint_limit;
          qvel_[k] = std::min(qvel_[k], 0.0);
        } else if (q_[k] < -cfg_.joint_limit) {
          q_[k] = -cfg_.joint_limit;
          qvel_[k] = std::max(qvel_[k], 0.0);
        }
      }
    }
    observe();
    const double distance = (fingertip_ - target_).norm();
    step_.reward = -distance - cfg_.control_cost * control;
    step_.diverged = !(q_.allFinite() && qvel_.allFinite());
    step_.terminated =
        step_.diverged || (cfg_.success_radius > 0 && distance < cfg_.success_radius);
    step_.truncated = false;
    step_.episode = {};  // RecordEpisodeStatistics or VectorEnv fill it
    ended_ = step_.terminated;
    return step_;
  }

  // Sets the state by hand (for tests and demonstrations) and returns its observation; the next
  // step() continues from it. NaN is refused; an infinite q or qvel is allowed, so that a test
  // can make the next step diverge (reported as diverged and terminated).
  const Observation& set_state(std::span<const double> q, std::span<const double> qvel,
                               double target_x, double target_y) {
    const std::string who = "odm::env::PlanarReacher::set_state: ";
    if (Index(q.size()) != cfg_.links || Index(qvel.size()) != cfg_.links)
      throw ShapeError(who + "q and qvel need " + std::to_string(cfg_.links) + " entries, got " +
                       std::to_string(q.size()) + " and " + std::to_string(qvel.size()));
    for (Index k = 0; k < cfg_.links; ++k)
      if (std::isnan(q[std::size_t(k)]) || std::isnan(qvel[std::size_t(k)]))
        throw ValueError(who + "joint " + std::to_string(k) + " has a NaN");
    if (!std::isfinite(target_x) || !std::isfinite(target_y))
      throw ValueError(who + "the target must be finite");
    for (Index k = 0; k < cfg_.links; ++k) q_[k] = q[std::size_t(k)], qvel_[k] = qvel[std::size_t(k)];
    target_ = {target_x, target_y};
    started_ = true;
    ended_ = false;
    observe();
    return step_.observation;
  }

  // Snapshot (snapshot.hpp): the RNG, joint state and target; the next steps then match.
  void save_snapshot(io::StateWriter& w) const {
    if (!started_ || ended_)
      throw UsageError("odm::env::PlanarReacher::save_snapshot: only inside an episode");
    w.bytes("reacher.body", morph_.name);
    w.engine("reacher.rng", rng_);
    save_vector(w, "reacher.q", q_);
    save_vector(w, "reacher.qvel", qvel_);
    w.f64("reacher.target_x", target_.x());
    w.f64("reacher.target_y", target_.y());
  }
  const Observation& load_snapshot(io::StateReader& r) {
    const std::string body = r.bytes("reacher.body");
    if (body != morph_.name)
      throw ValueError(r.what() + ": a snapshot of body '" + body + "', this one is '" + morph_.name + "'");
    r.engine("reacher.rng", rng_);
    load_vector(r, "reacher.q", q_);
    load_vector(r, "reacher.qvel", qvel_);
    target_.x() = r.f64("reacher.target_x");
    target_.y() = r.f64("reacher.target_y");
    if (!q_.allFinite() || !qvel_.allFinite() || !target_.allFinite())
      throw ValueError(r.what() + ": the reacher's state holds a NaN or infinity");
    started_ = true;
    ended_ = false;
    observe();
    return step_.observation;
  }

  const Eigen::VectorXd& q() const { return q_; }
  const Eigen::VectorXd& qvel() const { return qvel_; }
  const Eigen::Vector2d& target() const { return target_; }
  const Eigen::Vector2d& fingertip() const { return fingertip_; }
  double link_length() const { return link_length_; }

 private:
  bool passive(Index k) const { return cfg_.passive_wrist && k == cfg_.links - 1; }

  // Uniform in [-r, r] from the raw 64-bit stream: the same numbers with every standard library.
  double uniform(double r) {
    const double u = double(rng_() >> 11) * 0x1.0p-53;  // [0, 1)
    return r * (2 * u - 1);
  }

  void build_morphology() {
    const Index K = cfg_.links;
    Morphology& m = morph_;
    m.name = "planar_reacher" + std::to_string(K) + (cfg_.passive_wrist ? "_passive_wrist" : "");
    m.joints = K;
    m.obs_per_joint = 3;
    m.act_per_joint = 1;
    m.extero = 5;
    m.obs_mask.setConstant(K, 3, true);
    m.act_mask.setConstant(K, 1, true);
    if (cfg_.passive_wrist) m.obs_mask(K - 1, 2) = false, m.act_mask(K - 1, 0) = false;
    for (Index k = 0; k < K; ++k) {
      m.parent.push_back(k - 1);
      m.joint_names.push_back("joint" + std::to_string(k));
      if (m.act_mask(k, 0)) m.flat_action.emplace_back(k, 0);
    }
    using S = FlatObsEntry::Source;
    for (Index f : {0, 1})  // cos q, then sin q
      for (Index k = 0; k < K; ++k) m.flat_obs.push_back({S::joint, k, f});
    m.flat_obs.push_back({S::extero, -1, 0});
    m.flat_obs.push_back({S::extero, -1, 1});
    for (Index k = 0; k < K; ++k)
      if (m.obs_mask(k, 2)) m.flat_obs.push_back({S::joint, k, 2});
    for (Index e : {2, 3, 4}) m.flat_obs.push_back({S::extero, -1, e});
    m.action_low.setConstant(m.flat_action_size(), -1.0);
    m.action_high.setConstant(m.flat_action_size(), 1.0);
    m.validate();
  }

  void observe() {
    Observation& o = step_.observation;
    double phi = 0, x = 0, y = 0;
    for (Index k = 0; k < cfg_.links; ++k) {
      phi += q_[k];
      x += link_length_ * std::cos(phi);
      y += link_length_ * std::sin(phi);
      o.joints(k, 0) = std::cos(q_[k]);
      o.joints(k, 1) = std::sin(q_[k]);
      o.joints(k, 2) = passive(k) ? 0.0 : qvel_[k];  // a masked cell stays 0
    }
    fingertip_ = {x, y};
    o.extero << target_.x(), target_.y(), x - target_.x(), y - target_.y(), 0.0;
    o.flatten(morph_);
  }

  PlanarReacherConfig cfg_;
  Morphology morph_;
  Step step_;
  std::mt19937_64 rng_;
  Eigen::VectorXd q_, qvel_, torque_;
  Eigen::Vector2d target_ = Eigen::Vector2d::Zero(), fingertip_ = Eigen::Vector2d::Zero();
  double link_length_ = 0;
  bool started_ = false, ended_ = false;
};

static_assert(check_environment<PlanarReacher>());

}  // namespace odm::env
