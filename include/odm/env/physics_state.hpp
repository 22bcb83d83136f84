// Physics state: an optional capability of an environment whose next steps are a function of a
// position and a velocity vector (a simulator's generalised coordinates: MuJoCo's qpos, qvel).
// Datasets store it beside each observation (D4RL's infos/qpos, infos/qvel) so a user can set a
// simulator to the state a row was recorded in. Nothing here knows a simulator: an environment
// offers it by having these members, a tool checks for it with the concept (`if constexpr`), and
// an environment without it (the planar reacher) is recorded without states.
//
//   PhysicsSize e.physics_size() const                        {positions nq, velocities nv}
//   void e.physics_state(std::span<double> q, std::span<double> v) const   the current state
//   const Observation& e.set_physics_state(std::span<const double> q, std::span<const double> v)
//                                                              (optional) sets it, returns the
//                                                              observation there
//
// The state is the one the current observation was made in: after reset(), the episode's first;
// after step(), the state the step ended in.
#pragma once

#include <concepts>
#include <span>
#include <type_traits>
#include <vector>

#include "odm/core/eigen.hpp"
#include "odm/env/observation.hpp"

namespace odm::env {

struct PhysicsSize {
  Index positions = 0, velocities = 0;  // nq, nv
  bool operator==(const PhysicsSize&) const = default;
};

template <class E>
concept HasPhysicsState = requires(const E& e, std::span<double> q, std::span<double> v) {
  { e.physics_size() } -> std::same_as<PhysicsSize>;
  e.physics_state(q, v);
};

template <class E>
concept SettablePhysicsState =
    HasPhysicsState<E> && requires(E& e, std::span<const double> q, std::span<const double> v) {
      { e.set_physics_state(q, v) } -> std::same_as<const Observation&>;
    };

// A vector environment whose copies (v.environment(i)) have a physics state.
template <class R>
concept PhysicsStateRef = HasPhysicsState<std::remove_cvref_t<R>>;
template <class V>
concept VectorWithPhysicsState = requires(V& v, Index i) {
  { v.environment(i) } -> PhysicsStateRef;
};

// The sizes of copy 0's state; {0, 0} when the copies have none (nothing to record).
template <class V>
PhysicsSize physics_size_of(V& venv) {
  if constexpr (VectorWithPhysicsState<V>) return venv.environment(0).physics_size();
  else return {};
}

// Copy i's state into float32 rows q (nq entries) and v (nv), as datasets store it; `scratch`
// holds nq + nv doubles, sized by the caller once, so a step allocates nothing.
template <VectorWithPhysicsState V>
void physics_state_as_float(V& venv, Index i, std::vector<double>& scratch, float* q, float* v) {
  const auto& e = venv.environment(i);
  const PhysicsSize s = e.physics_size();
  const std::span<double> all(scratch.data(), std::size_t(s.positions + s.velocities));
  e.physics_state(all.first(std::size_t(s.positions)), all.last(std::size_t(s.velocities)));
  for (Index k = 0; k < s.positions; ++k) q[k] = float(all[std::size_t(k)]);
  for (Index k = 0; k < s.velocities; ++k) v[k] = float(all[std::size_t(s.positions + k)]);
}

}  // namespace odm::env
