// Generalised advantage estimation (Schulman et al. 2016) over a rollout of T steps of N copies.
//
//   delta_t = r_t + gamma * V_next - V(s_t)
//   A_t     = delta_t + gamma * lambda * A_{t+1}     (the chain stops where an episode ended)
//   R_t     = A_t + V(s_t)                             (the critic's target, a lambda-return)
//
// V_next is what follows step t of that copy:
//   terminated at t  -> 0                 (the task ended: nothing to bootstrap)
//   truncated at t   -> V(final obs)      (cut by a limit: the episode would have gone on)
//   otherwise        -> V(s_{t+1}), or at the last step of the rollout V(observation after it).
// Arrays are T x N, row t = step t, column i = copy i (the layout the vector env produces).
#pragma once

#include <cmath>
#include <cstdint>
#include <span>
#include <string>

#include "odm/core/eigen.hpp"
#include "odm/core/error.hpp"

namespace odm::rl {


// How a step ended its episode.
enum class StepEnd : std::uint8_t { none = 0, terminated = 1, truncated = 2 };

struct GaeInputs {
  Eigen::Ref<const RowMatrix<double>> rewards;       // T x N
  Eigen::Ref<const RowMatrix<double>> values;        // T x N, V(s_t) under the rollout policy
  std::span<const StepEnd> ends;                     // T * N, row-major like the matrices
  Eigen::Ref<const RowMatrix<double>> final_values;  // T x N, V(final obs); read where truncated
  Eigen::Ref<const Eigen::VectorXd> last_values;     // N, V(observation after the last step)
};

// Writes advantages and returns (T x N, resized only if their shape differs).
inline void compute_gae(const GaeInputs& in, double gamma, double lambda,
                        RowMatrix<double>& advantages, RowMatrix<double>& returns) {
  const Index T = in.rewards.rows(), N = in.rewards.cols();
  auto fail = [](const std::string& what) { throw ShapeError("odm::rl::compute_gae: " + what); };
  if (in.values.rows() != T || in.values.cols() != N)
    fail("values are " + shape_string(in.values.rows(), in.values.cols()) + ", rewards " +
         shape_string(T, N));
  if (in.final_values.rows() != T || in.final_values.cols() != N)
    fail("final_values are " + shape_string(in.final_values.rows(), in.final_values.cols()) +
         ", rewards " + shape_string(T, N));
  if (Index(in.ends.size()) != T * N)
    fail("ends has " + std::to_string(in.ends.size()) + " entries, expected T * N = " +
         std::to_string(T * N));
  if (in.last_values.size() != N)
    fail("last_values has " + std::to_string(in.last_values.size()) + " entries, expected N = " +
         std::to_string(N));
  if (!(gamma >= 0 && gamma <= 1) || !(lambda >= 0 && lambda <= 1))
    throw ValueError("odm::rl::compute_gae: gamma and lambda must lie in [0, 1] (got " +
                     std::to_string(gamma) + ", " + std::to_string(lambda) + ")");
  if (advantages.rows() != T || advantages.cols() != N) advantages.resize(T, N);
  if (returns.rows() != T || returns.cols() != N) returns.resize(T, N);

  for (Index t = T; t-- > 0;) {
    for (Index i = 0; i < N; ++i) {
      const StepEnd end = in.ends[std::size_t(t * N + i)];
      const double next_value = end == StepEnd::terminated ? 0.0
                                : end == StepEnd::truncated ? in.final_values(t, i)
                                : t + 1 < T                 ? in.values(t + 1, i)
                                                            : in.last_values[i];
      const double carry = (end != StepEnd::none || t + 1 == T) ? 0.0 : advantages(t + 1, i);
      const double delta = in.rewards(t, i) + gamma * next_value - in.values(t, i);
      advantages(t, i) = delta + gamma * lambda * carry;
      returns(t, i) = advantages(t, i) + in.values(t, i);
    }
  }
}

}  // namespace odm::rl
