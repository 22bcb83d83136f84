// A task: what a body is asked to do. It decides the morphology and observation, the reset
// distribution, the reward and the termination; the environment (mujoco_env.hpp) does the rest.
// A task object belongs to one environment copy, so it may keep per-step state (the x position
// before a step, say). State that lives longer than one step (set at reset, read later) must go
// through save_state/load_state, or a resumed run would not continue exactly.
#pragma once

#include <mujoco/mujoco.h>

#include <cstdint>
#include <random>
#include <span>
#include <string>

#include "odm/env/morphology.hpp"
#include "odm/env/observation.hpp"
#include "odm/io/state_stream.hpp"

namespace odm::mujoco {

using Rng = std::mt19937_64;

class Task {
 public:
  virtual ~Task() = default;
  virtual int frame_skip() const = 0;
  virtual Index max_steps() const = 0;
  // True when obs or reward read cfrc_ext (contact forces): the env then runs mj_rnePostConstraint.
  virtual bool needs_contact_forces() const { return false; }
  // True when the task rewrites parts of the model every episode (terrain heights, obstacle
  // boxes): the environment then gives its copy a private model, handed over once by
  // attach_model() before morphology(); reset() and load_state() may write into it.
  virtual bool rewrites_model() const { return false; }
  virtual void attach_model(mjModel*) {}
  // Called once, by the environment's constructor; the task may keep what it needs (body ids).
  virtual env::Morphology morphology(const mjModel* m) = 0;
  // Sets the initial qpos/qvel (d holds the model's reset state); the env then calls mj_forward.
  virtual void reset(const mjModel* m, mjData* d, Rng& rng) = 0;
  // Fills obs (already sized) from d.
  virtual void observe(const mjModel* m, const mjData* d, env::Observation& obs) const = 0;
  // Called before the action is simulated (pre-step quantities, Reacher's pre-step reward).
  virtual void before_step(const mjModel* m, const mjData* d, std::span<const double> action) = 0;
  // Turns the action into controls, once per step after before_step: by default ctrl = action
  // (one entry per actuator). A task whose actions are not motor commands (the ragdoll's target
  // angles and strengths) writes ctrl itself here, or per physics step in before_substep.
  virtual void control(const mjModel* m, mjData* d, std::span<const double> action) {
    for (int i = 0; i < m->nu; ++i) d->ctrl[i] = action[std::size_t(i)];
  }
  // Called before each of the frame_skip physics steps after the first (a controller running at
  // the physics rate); control() covers the first.
  virtual void before_substep(const mjModel*, mjData*) {}
  virtual double reward(const mjModel* m, const mjData* d, std::span<const double> action) = 0;
  virtual bool terminated(const mjModel* m, const mjData* d) const = 0;
  // Snapshot of the state that lives across steps (none by default).
  virtual void save_state(io::StateWriter&) const {}
  virtual void load_state(io::StateReader&) {}
};

// Gymnasium's reset noise helpers.
inline void add_uniform(double* x, int n, double scale, Rng& rng) {
  std::uniform_real_distribution<double> u(-scale, scale);
  for (int i = 0; i < n; ++i) x[i] += u(rng);
}
inline void add_normal(double* x, int n, double scale, Rng& rng) {
  std::normal_distribution<double> g(0.0, 1.0);
  for (int i = 0; i < n; ++i) x[i] += scale * g(rng);
}
inline double squared_norm(std::span<const double> a) {
  double s = 0;
  for (double v : a) s += v * v;
  return s;
}

}  // namespace odm::mujoco
