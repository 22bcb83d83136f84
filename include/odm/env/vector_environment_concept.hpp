// The VectorEnvironment concept: what VectorEnv offers and its vector-level wrappers
// (NormalizeObservation, ScaleReward) both offer, so the wrappers stack and a trainer takes any.
#pragma once

#include <concepts>
#include <cstdint>

#include "odm/env/morphology.hpp"
#include "odm/env/observation.hpp"

namespace odm::env {

template <class V>
concept VectorEnvironment = requires(V& v, const V& cv, std::uint64_t seed,
                                     const RowMatrix<double>& actions, Index i) {
  { cv.size() } -> std::same_as<Index>;
  { cv.morphology() } -> std::same_as<const Morphology&>;
  v.reset(seed);
  v.step(actions);
  { cv.observation(i) } -> std::same_as<const Observation&>;
  { cv.final_observation(i) } -> std::same_as<const Observation&>;
  { cv.reward(i) } -> std::same_as<double>;
  { cv.terminated(i) } -> std::same_as<bool>;
  { cv.truncated(i) } -> std::same_as<bool>;
  { cv.diverged(i) } -> std::same_as<bool>;
  { cv.done(i) } -> std::same_as<bool>;
  { cv.episode(i) } -> std::same_as<const EpisodeEnd&>;
  { cv.flat_observations() } -> std::same_as<const RowMatrix<double>&>;
  { cv.rewards() } -> std::same_as<const Eigen::VectorXd&>;
};

}  // namespace odm::env
