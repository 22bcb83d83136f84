// The Environment concept: what odm needs from a body and a task, and nothing about agents.
//
//   const Morphology&  e.morphology() const      fixed for the environment's life
//   const Observation& e.reset(std::uint64_t seed)  starts an episode, seeds the environment's RNG
//   const Step&        e.step(std::span<const double> action)   flat action, n_a entries
//
// reset and step return references to buffers the environment owns (valid until its next call),
// so a step allocates nothing. Semantics are Gymnasium's: `terminated` ends the task (no
// bootstrap), `truncated` cuts it at a limit (bootstrap from the final observation). An action of
// the wrong size or with a NaN or infinity throws odm::ShapeError / odm::ValueError.
#pragma once

#include <cmath>
#include <concepts>
#include <cstdint>
#include <span>

#include "odm/env/morphology.hpp"
#include "odm/env/observation.hpp"

namespace odm::env {

template <class E>
concept HasMorphology = requires(const E& e) {
  { e.morphology() } -> std::same_as<const Morphology&>;
};
template <class E>
concept HasReset = requires(E& e, std::uint64_t seed) {
  { e.reset(seed) } -> std::same_as<const Observation&>;
};
template <class E>
concept HasStep = requires(E& e, std::span<const double> action) {
  { e.step(action) } -> std::same_as<const Step&>;
};

template <class E>
concept Environment = HasMorphology<E> && HasReset<E> && HasStep<E>;

// Spells out which part of the concept a type misses; use it where a template takes an
// environment, so the compile error is one readable line instead of a wall of candidates.
template <class E>
constexpr bool check_environment() {
  static_assert(HasMorphology<E>,
                "odm::env::Environment: needs `const Morphology& morphology() const`");
  static_assert(HasReset<E>,
                "odm::env::Environment: needs `const Observation& reset(std::uint64_t seed)`");
  static_assert(HasStep<E>,
                "odm::env::Environment: needs `const Step& step(std::span<const double> action)`");
  return Environment<E>;
}

// Throws if the action does not fit the body or holds a NaN or infinity (environments call it first).
inline void check_action(const Morphology& m, std::span<const double> action) {
  if (Index(action.size()) != m.flat_action_size())
    throw ShapeError("odm::env::step: action has " + std::to_string(action.size()) +
                     " entries, body '" + m.name + "' takes " +
                     std::to_string(m.flat_action_size()));
  for (std::size_t i = 0; i < action.size(); ++i)
    if (!std::isfinite(action[i]))
      throw ValueError("odm::env::step: action[" + std::to_string(i) + "] of body '" + m.name +
                       "' is " + std::to_string(action[i]));
}

// Throws ShapeError if an observation's grid, exteroception or flat vector does not have the
// sizes the morphology gives (VectorEnv checks every observation it takes from a copy).
inline void check_observation(const Morphology& m, const Observation& o) {
  if (o.joints.rows() != m.joints || o.joints.cols() != m.obs_per_joint ||
      o.extero.size() != m.extero || o.flat.size() != m.flat_obs_size())
    throw ShapeError("odm::env: observation of body '" + m.name + "' has grid " +
                     shape_string(o.joints.rows(), o.joints.cols()) + ", extero " +
                     std::to_string(o.extero.size()) + ", flat " + std::to_string(o.flat.size()) +
                     "; its morphology says " + shape_string(m.joints, m.obs_per_joint) + ", " +
                     std::to_string(m.extero) + ", " + std::to_string(m.flat_obs_size()));
}

}  // namespace odm::env
