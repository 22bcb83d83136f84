// MujocoEnv: one copy of a MuJoCo body and task behind odm::env::Environment.
//
// It shares the read-only mjModel (or, for a task whose world changes per episode, owns a private
// copy: Task::rewrites_model) and owns one mjData. step() validates the action, applies it for
// the task's frame skip, and watches MuJoCo's bad-qpos/qvel/qacc warning counters around every
// mj_step: MuJoCo 2.2.2 resets a diverged simulation silently, so a rise in a counter (or a
// non-finite state afterwards) ends the episode as terminated with `diverged` set; so does a full
// contact or constraint buffer, after which MuJoCo drops constraints. A MuJoCo error
// (SimulatorError) leaves the copy needing a reset. Nothing is allocated per step.
//
// Snapshots (odm/env/snapshot.hpp) replay the last MuJoCo call: mjData's derived fields after
// mj_step (positions, contact forces) belong to intermediate states of the integrator, which
// cannot be recomputed from qpos/qvel. So the inputs of the last call (mj_forward at reset, or
// the step's final mj_step) are kept, about nq + 3 nv + nu numbers a step, and a restore sets
// them and makes that call again: mjData then holds what it held, bit for bit
// (docs/design/0038).
//
// The physics state (odm/env/physics_state.hpp) is mjData's qpos and qvel, what the observation
// was made in; set_physics_state() is Gym's set_state (qpos, qvel, then mj_forward). Gym's and
// MetaMorph's observations read body positions that mj_step left at the start of its last
// substep, so for bodies whose observation has such entries (Unimal, ragdoll, reacher, ant's
// contact forces) the observation there differs from the recorded one by that substep's motion;
// for those made of qpos and qvel alone (hopper, halfcheetah, walker2d, swimmer) it is the same.
#pragma once

#include <mujoco/mujoco.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "odm/env/environment.hpp"
#include "odm/env/physics_state.hpp"
#include "odm/env/snapshot.hpp"
#include "odm_mujoco/handlers.hpp"
#include "odm_mujoco/model.hpp"
#include "odm_mujoco/task.hpp"

namespace odm::mujoco {

class MujocoEnv {
 public:
  MujocoEnv(ModelPtr model, std::unique_ptr<Task> task)
      : model_(std::move(model)), task_(std::move(task)) {
    install_handlers();
    if (!model_ || !task_) throw ValueError("odm::mujoco::MujocoEnv: null model or task");
    if (task_->rewrites_model()) {
      // This copy's world changes per episode: a private model, so copies never share it.
      mjModel* own = mj_copyModel(nullptr, model_.get());
      if (!own) throw ValueError("odm::mujoco::MujocoEnv: mj_copyModel failed");
      model_ = detail::own(own);
      task_->attach_model(own);
    }
    data_.reset(mj_makeData(model_.get()));
    if (!data_) throw ValueError("odm::mujoco::MujocoEnv: mj_makeData failed");
    morphology_ = task_->morphology(model_.get());
    morphology_.validate();
    step_.observation.resize(morphology_);
    const mjModel* m = model_.get();
    last_call_.qpos.resize(std::size_t(m->nq));
    last_call_.qvel.resize(std::size_t(m->nv));
    last_call_.act.resize(std::size_t(m->na));
    last_call_.qacc_warmstart.resize(std::size_t(m->nv));
    last_call_.ctrl.resize(std::size_t(m->nu));
    last_call_.qfrc_applied.resize(std::size_t(m->nv));
    last_call_.xfrc_applied.resize(std::size_t(6 * m->nbody));
    last_call_.mocap_pos.resize(std::size_t(3 * m->nmocap));
    last_call_.mocap_quat.resize(std::size_t(4 * m->nmocap));
    last_call_.userdata.resize(std::size_t(m->nuserdata));
  }

  const env::Morphology& morphology() const { return morphology_; }

  const env::Observation& reset(std::uint64_t seed) {
    const mjModel* m = model_.get();
    mjData* d = data_.get();
    running_ = false;
    rng_.seed(seed);
    try {
      mj_resetData(m, d);
      task_->reset(m, d, rng_);
      last_call_.capture(m, d, Call::forward);
      mj_forward(m, d);
      if (task_->needs_contact_forces()) mj_rnePostConstraint(m, d);
    } catch (const SimulatorError& e) {
      throw SimulatorError("odm::mujoco::MujocoEnv '" + morphology_.name + "': reset: " + e.what());
    }
    if (bad_state())
      throw ValueError("odm::mujoco::MujocoEnv '" + morphology_.name +
                       "': reset gives a non-finite state");
    task_->observe(m, d, step_.observation);
    running_ = true;
    steps_ = 0;
    return_ = 0;
    return step_.observation;
  }

  const env::Step& step(std::span<const double> action) {
    if (!running_)
      throw UsageError("odm::mujoco::MujocoEnv '" + morphology_.name +
                       "': step() before reset() or after the episode ended; call reset(seed)");
    env::check_action(morphology_, action);
    const mjModel* m = model_.get();
    mjData* d = data_.get();
    running_ = false;  // until this step completes: a MuJoCo error leaves the copy needing reset
    try {
      task_->before_step(m, d, action);
      task_->control(m, d, action);
      bool diverged = false;
      for (int k = 0; k < task_->frame_skip() && !diverged; ++k) {
        if (k > 0) task_->before_substep(m, d);
        // Zeroed first: mj_resetData (inside a silent reset) zeroes them and sets the one that
        // fired back to 1, so comparing with the old count could miss a repeat.
        for (int w : kFailureWarnings) d->warning[w].number = 0;
        if (k == task_->frame_skip() - 1) last_call_.capture(m, d, Call::step);
        mj_step(m, d);
        for (int w : kFailureWarnings) diverged = diverged || d->warning[w].number > 0;
      }
      diverged = diverged || bad_state();
      ++steps_;
      step_.diverged = diverged;
      if (diverged) {
        // The state was reset under us: keep the last good observation and give no reward.
        step_.reward = 0;
        step_.terminated = true;
      } else {
        if (task_->needs_contact_forces()) mj_rnePostConstraint(m, d);
        task_->observe(m, d, step_.observation);
        step_.reward = task_->reward(m, d, action);
        step_.terminated = task_->terminated(m, d);
      }
    } catch (const SimulatorError& e) {
      throw SimulatorError("odm::mujoco::MujocoEnv '" + morphology_.name + "': step: " + e.what());
    }
    step_.truncated = !step_.terminated && steps_ >= task_->max_steps();
    return_ += step_.reward;
    running_ = !step_.done();
    if (step_.done()) step_.episode = {return_, steps_};
    return step_;
  }

  void save_snapshot(io::StateWriter& w) const {
    if (!running_)
      throw UsageError("odm::mujoco::MujocoEnv '" + morphology_.name +
                       "': save_snapshot: only inside an episode (after reset, before it ends)");
    w.bytes("mujoco.body", morphology_.name);
    w.engine("mujoco.rng", rng_);
    w.u64("mujoco.steps", std::uint64_t(steps_));
    w.f64("mujoco.return", return_);
    last_call_.save(w);
    task_->save_state(w);
  }
  const env::Observation& load_snapshot(io::StateReader& r) {
    const std::string body = r.bytes("mujoco.body");
    if (body != morphology_.name)
      throw ValueError(r.what() + ": a snapshot of body '" + body + "', this copy is '" +
                       morphology_.name + "'");
    running_ = false;
    r.engine("mujoco.rng", rng_);
    steps_ = r.count("mujoco.steps", task_->max_steps() - 1);  // inside an episode
    return_ = r.f64("mujoco.return");
    last_call_.load(r);
    task_->load_state(r);
    // MuJoCo would reset a bad state silently during the replay: refuse it by name instead.
    if (!last_call_.finite())
      throw ValueError(r.what() + ": the snapshot of '" + morphology_.name +
                       "' holds a NaN, infinity or value beyond mjMAXVAL");
    const mjModel* m = model_.get();
    mjData* d = data_.get();
    try {
      mj_resetData(m, d);
      last_call_.apply(m, d);
      if (last_call_.call == Call::forward) {
        mj_forward(m, d);
      } else {
        for (int w : kFailureWarnings) d->warning[w].number = 0;
        mj_step(m, d);
        for (int w : kFailureWarnings)
          if (d->warning[w].number > 0)
            throw ValueError(r.what() + ": replaying the snapshot of '" + morphology_.name +
                             "' makes MuJoCo warn (" + std::to_string(w) + "): not a state this run reached");
      }
      if (task_->needs_contact_forces()) mj_rnePostConstraint(m, d);
    } catch (const SimulatorError& e) {
      throw SimulatorError("odm::mujoco::MujocoEnv '" + morphology_.name + "': load_snapshot: " +
                           e.what());
    }
    if (bad_state())
      throw ValueError(r.what() + ": the snapshot of '" + morphology_.name +
                       "' gives a non-finite state");
    task_->observe(m, d, step_.observation);
    running_ = true;
    return step_.observation;
  }

  env::PhysicsSize physics_size() const { return {model_->nq, model_->nv}; }
  void physics_state(std::span<double> q, std::span<double> v) const {
    check_physics_size("physics_state", q.size(), v.size());
    std::copy_n(data_->qpos, model_->nq, q.data());
    std::copy_n(data_->qvel, model_->nv, v.data());
  }
  // Within an episode (after reset), as D4RL users set a recorded row's state: time, actuator
  // and task state stay; a snapshot taken afterwards replays this state's mj_forward.
  const env::Observation& set_physics_state(std::span<const double> q, std::span<const double> v) {
    check_physics_size("set_physics_state", q.size(), v.size());
    if (!running_)
      throw UsageError("odm::mujoco::MujocoEnv '" + morphology_.name +
                       "': set_physics_state: call reset(seed) first");
    for (std::size_t i = 0; i < q.size() + v.size(); ++i) {
      const double x = i < q.size() ? q[i] : v[i - q.size()];
      if (!std::isfinite(x) || std::abs(x) > mjMAXVAL)
        throw ValueError("odm::mujoco::MujocoEnv '" + morphology_.name + "': set_physics_state: " +
                         (i < q.size() ? "qpos[" + std::to_string(i) : "qvel[" + std::to_string(i - q.size())) +
                         "] is " + std::to_string(x) + " (must be finite, at most mjMAXVAL)");
    }
    const mjModel* m = model_.get();
    mjData* d = data_.get();
    running_ = false;
    try {
      std::copy(q.begin(), q.end(), d->qpos);
      std::copy(v.begin(), v.end(), d->qvel);
      last_call_.capture(m, d, Call::forward);
      mj_forward(m, d);
      if (task_->needs_contact_forces()) mj_rnePostConstraint(m, d);
    } catch (const SimulatorError& e) {
      throw SimulatorError("odm::mujoco::MujocoEnv '" + morphology_.name + "': set_physics_state: " + e.what());
    }
    task_->observe(m, d, step_.observation);
    running_ = true;
    return step_.observation;
  }

  // For tests and tools: the model, this copy's data, and the task.
  const mjModel* model() const { return model_.get(); }
  mjData* data() { return data_.get(); }
  const ModelPtr& shared_model() const { return model_; }
  Task& task() { return *task_; }
  double dt() const { return model_->opt.timestep * task_->frame_skip(); }

 private:
  // A diverged state (MuJoCo then resets the data silently), or full contact/constraint buffers
  // (MuJoCo then drops constraints and the physics is wrong): either ends the episode.
  static constexpr int kFailureWarnings[] = {mjWARN_BADQPOS, mjWARN_BADQVEL, mjWARN_BADQACC,
                                             mjWARN_CONTACTFULL, mjWARN_CNSTRFULL};

  void check_physics_size(const char* what, std::size_t nq, std::size_t nv) const {
    if (nq != std::size_t(model_->nq) || nv != std::size_t(model_->nv))
      throw ShapeError("odm::mujoco::MujocoEnv '" + morphology_.name + "': " + what + ": qpos has " +
                       std::to_string(nq) + " entries and qvel " + std::to_string(nv) + ", the model has nq = " +
                       std::to_string(model_->nq) + ", nv = " + std::to_string(model_->nv));
  }

  bool bad_state() const {
    const mjModel* m = model_.get();
    const mjData* d = data_.get();
    for (int i = 0; i < m->nq; ++i)
      if (!std::isfinite(d->qpos[i]) || std::abs(d->qpos[i]) > mjMAXVAL) return true;
    for (int i = 0; i < m->nv; ++i)
      if (!std::isfinite(d->qvel[i]) || std::abs(d->qvel[i]) > mjMAXVAL) return true;
    return false;
  }

  // The inputs of the last mj_forward (reset) or final mj_step of a step: what a snapshot replays.
  enum class Call : std::uint64_t { forward = 1, step = 2 };
  struct LastCall {
    Call call = Call::forward;
    double time = 0;
    std::vector<double> qpos, qvel, act, qacc_warmstart, ctrl, qfrc_applied, xfrc_applied,
        mocap_pos, mocap_quat, userdata;

    void capture(const mjModel* m, const mjData* d, Call c) {
      call = c;
      time = d->time;
      std::copy_n(d->qpos, m->nq, qpos.data());
      std::copy_n(d->qvel, m->nv, qvel.data());
      std::copy_n(d->act, m->na, act.data());
      std::copy_n(d->qacc_warmstart, m->nv, qacc_warmstart.data());
      std::copy_n(d->ctrl, m->nu, ctrl.data());
      std::copy_n(d->qfrc_applied, m->nv, qfrc_applied.data());
      std::copy_n(d->xfrc_applied, 6 * m->nbody, xfrc_applied.data());
      std::copy_n(d->mocap_pos, 3 * m->nmocap, mocap_pos.data());
      std::copy_n(d->mocap_quat, 4 * m->nmocap, mocap_quat.data());
      std::copy_n(d->userdata, m->nuserdata, userdata.data());
    }
    void apply(const mjModel* m, mjData* d) const {
      d->time = time;
      std::copy_n(qpos.data(), m->nq, d->qpos);
      std::copy_n(qvel.data(), m->nv, d->qvel);
      std::copy_n(act.data(), m->na, d->act);
      std::copy_n(qacc_warmstart.data(), m->nv, d->qacc_warmstart);
      std::copy_n(ctrl.data(), m->nu, d->ctrl);
      std::copy_n(qfrc_applied.data(), m->nv, d->qfrc_applied);
      std::copy_n(xfrc_applied.data(), 6 * m->nbody, d->xfrc_applied);
      std::copy_n(mocap_pos.data(), 3 * m->nmocap, d->mocap_pos);
      std::copy_n(mocap_quat.data(), 4 * m->nmocap, d->mocap_quat);
      std::copy_n(userdata.data(), m->nuserdata, d->userdata);
    }
    bool finite() const {
      auto ok = [](const std::vector<double>& v) {
        return std::all_of(v.begin(), v.end(),
                           [](double x) { return std::isfinite(x) && std::abs(x) <= mjMAXVAL; });
      };
      return std::isfinite(time) && ok(qpos) && ok(qvel) && ok(act) && ok(qacc_warmstart) &&
             ok(ctrl) && ok(qfrc_applied) && ok(xfrc_applied) && ok(mocap_pos) && ok(mocap_quat) &&
             ok(userdata);
    }
    void save(io::StateWriter& w) const {
      w.u64("mujoco.call", std::uint64_t(call));
      w.f64("mujoco.time", time);
      w.f64s("mujoco.qpos", qpos);
      w.f64s("mujoco.qvel", qvel);
      w.f64s("mujoco.act", act);
      w.f64s("mujoco.qacc_warmstart", qacc_warmstart);
      w.f64s("mujoco.ctrl", ctrl);
      w.f64s("mujoco.qfrc_applied", qfrc_applied);
      w.f64s("mujoco.xfrc_applied", xfrc_applied);
      w.f64s("mujoco.mocap_pos", mocap_pos);
      w.f64s("mujoco.mocap_quat", mocap_quat);
      w.f64s("mujoco.userdata", userdata);
    }
    void load(io::StateReader& r) {
      const std::uint64_t c = r.u64("mujoco.call");
      if (c != std::uint64_t(Call::forward) && c != std::uint64_t(Call::step))
        throw ValueError(r.what() + ": field 'mujoco.call' is " + std::to_string(c) +
                         ", not 1 (reset) or 2 (step)");
      call = Call(c);
      time = r.f64("mujoco.time");
      r.f64s("mujoco.qpos", qpos);
      r.f64s("mujoco.qvel", qvel);
      r.f64s("mujoco.act", act);
      r.f64s("mujoco.qacc_warmstart", qacc_warmstart);
      r.f64s("mujoco.ctrl", ctrl);
      r.f64s("mujoco.qfrc_applied", qfrc_applied);
      r.f64s("mujoco.xfrc_applied", xfrc_applied);
      r.f64s("mujoco.mocap_pos", mocap_pos);
      r.f64s("mujoco.mocap_quat", mocap_quat);
      r.f64s("mujoco.userdata", userdata);
    }
  };

  ModelPtr model_;
  std::unique_ptr<Task> task_;
  DataPtr data_;
  env::Morphology morphology_;
  env::Step step_;
  Rng rng_;
  LastCall last_call_;
  bool running_ = false;
  Index steps_ = 0;
  double return_ = 0;
};

static_assert(env::check_environment<MujocoEnv>());
static_assert(env::Snapshottable<MujocoEnv>);
static_assert(env::SettablePhysicsState<MujocoEnv>);

}  // namespace odm::mujoco
