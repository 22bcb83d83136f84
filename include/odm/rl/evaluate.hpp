// evaluate: runs an Agent for a number of whole episodes on a vector environment and reports
// mean and standard deviation of the episode return and length.
//
// As SB3's evaluate_policy, copy i contributes (episodes + i) / N episodes, so the result is not
// biased towards short episodes by counting whichever copies finish first. Actions are clipped to
// the action bounds, as in training. An agent that keeps per-copy context (WindowedActor) is told
// when all copies reset (reset_context) and when a copy's episode ends (episode_ended); one
// conditioned on returns (DtAgent) is given each step's rewards (observe_rewards).
#pragma once

#include <cmath>
#include <cstdint>
#include <random>
#include <string>
#include <vector>

#include "odm/core/eigen.hpp"
#include "odm/core/error.hpp"
#include "odm/env/vector_environment_concept.hpp"
#include "odm/rl/policy.hpp"  // Agent, clip_to_bounds

namespace odm::rl {

struct EvaluationResult {
  Index episodes = 0;
  double mean_return = 0, std_return = 0;
  double mean_length = 0, std_length = 0;
  std::vector<double> returns;  // one per episode, in the order they ended
  std::vector<Index> lengths;
};

template <env::VectorEnvironment Env, Agent A>
EvaluationResult evaluate(Env& env, A& agent, Index episodes, std::uint64_t seed,
                          bool deterministic, long max_steps = 100'000'000) {
  if (episodes < 1) throw ValueError("odm::rl::evaluate: episodes must be at least 1");
  const Index N = env.size();
  std::vector<Index> target(static_cast<std::size_t>(N)), done(static_cast<std::size_t>(N), 0);
  for (Index i = 0; i < N; ++i) target[std::size_t(i)] = (episodes + i) / N;
  std::mt19937_64 rng(seed);
  env.reset(seed);
  if constexpr (requires { agent.reset_context(); }) agent.reset_context();
  RowMatrix<double> actions;
  EvaluationResult r;
  long steps = 0;
  while (Index(r.returns.size()) < episodes) {
    if (++steps > max_steps)
      throw ValueError("odm::rl::evaluate: no result after " + std::to_string(max_steps) +
                       " steps; do the episodes of body '" + env.morphology().name + "' end?");
    agent.act(env.flat_observations(), rng, deterministic, actions);
    clip_to_bounds(env.morphology(), actions);
    env.step(actions);
    if constexpr (requires { agent.observe_rewards(env.rewards()); }) agent.observe_rewards(env.rewards());
    for (Index i = 0; i < N; ++i) {
      const std::size_t c = std::size_t(i);
      if constexpr (requires { agent.episode_ended(i); })
        if (env.terminated(i) || env.truncated(i)) agent.episode_ended(i);
      if ((env.terminated(i) || env.truncated(i)) && done[c] < target[c]) {
        ++done[c];
        r.returns.push_back(env.episode(i).episode_return);
        r.lengths.push_back(env.episode(i).length);
      }
    }
  }
  r.episodes = Index(r.returns.size());
  const double n = double(r.episodes);
  for (Index k = 0; k < r.episodes; ++k) {
    r.mean_return += r.returns[std::size_t(k)] / n;
    r.mean_length += double(r.lengths[std::size_t(k)]) / n;
  }
  for (Index k = 0; k < r.episodes; ++k) {
    r.std_return += std::pow(r.returns[std::size_t(k)] - r.mean_return, 2) / n;
    r.std_length += std::pow(double(r.lengths[std::size_t(k)]) - r.mean_length, 2) / n;
  }
  r.std_return = std::sqrt(r.std_return);
  r.std_length = std::sqrt(r.std_length);
  return r;
}

}  // namespace odm::rl
