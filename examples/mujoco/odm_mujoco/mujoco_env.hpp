// MujocoEnv: one copy of a MuJoCo body and task behind odm::env::Environment.
//
// It shares the read-only mjModel and owns one mjData. step() validates the action, applies it for
// the task's frame skip, and watches MuJoCo's bad-qpos/qvel/qacc warning counters around every
// mj_step: MuJoCo 2.2.2 resets a diverged simulation silently, so a rise in a counter (or a
// non-finite state afterwards) ends the episode as terminated with `diverged` set; so does a full
// contact or constraint buffer, after which MuJoCo drops constraints. A MuJoCo error
// (SimulatorError) leaves the copy needing a reset. Nothing is allocated per step.
#pragma once

#include <mujoco/mujoco.h>

#include <cmath>
#include <cstdint>
#include <memory>
#include <span>
#include <string>

#include "odm/env/environment.hpp"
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
    data_.reset(mj_makeData(model_.get()));
    if (!data_) throw ValueError("odm::mujoco::MujocoEnv: mj_makeData failed");
    morphology_ = task_->morphology(model_.get());
    morphology_.validate();
    step_.observation.resize(morphology_);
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
      for (int i = 0; i < m->nu; ++i) d->ctrl[i] = action[std::size_t(i)];
      bool diverged = false;
      for (int k = 0; k < task_->frame_skip() && !diverged; ++k) {
        // Zeroed first: mj_resetData (inside a silent reset) zeroes them and sets the one that
        // fired back to 1, so comparing with the old count could miss a repeat.
        for (int w : kFailureWarnings) d->warning[w].number = 0;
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

  bool bad_state() const {
    const mjModel* m = model_.get();
    const mjData* d = data_.get();
    for (int i = 0; i < m->nq; ++i)
      if (!std::isfinite(d->qpos[i]) || std::abs(d->qpos[i]) > mjMAXVAL) return true;
    for (int i = 0; i < m->nv; ++i)
      if (!std::isfinite(d->qvel[i]) || std::abs(d->qvel[i]) > mjMAXVAL) return true;
    return false;
  }

  ModelPtr model_;
  std::unique_ptr<Task> task_;
  DataPtr data_;
  env::Morphology morphology_;
  env::Step step_;
  Rng rng_;
  bool running_ = false;
  Index steps_ = 0;
  double return_ = 0;
};

static_assert(env::check_environment<MujocoEnv>());

}  // namespace odm::mujoco
