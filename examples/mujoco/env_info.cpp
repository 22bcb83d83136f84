// env_info: loads a body, prints its per-joint morphology, and steps it with random actions.
//
//   env_info --body hopper                   a Gymnasium v4 body/task by name
//   env_info --unimal path/to/unimal.xml     a Unimal MJCF, rewritten as MetaMorph does
#include <chrono>
#include <cstdio>
#include <random>
#include <vector>

#include "../common/cli.hpp"
#include "odm_mujoco/bodies.hpp"
#include "odm_mujoco/unimal.hpp"

namespace {

void print_morphology(const odm::env::Morphology& m) {
  std::printf(
      "body %s: K=%td joints, n=%td obs and m=%td actions per joint, x=%td extero, "
      "n_s=%td, n_a=%td, masked obs %td, masked act %td\n",
      m.name.c_str(), m.joints, m.obs_per_joint, m.act_per_joint, m.extero, m.flat_obs_size(),
      m.flat_action_size(), m.obs_mask.size() - m.obs_mask.count(),
      m.act_mask.size() - m.act_mask.count());
  std::printf("  %-3s %-22s %-6s %-10s %s\n", "k", "joint", "parent", "obs mask", "act mask");
  for (odm::Index k = 0; k < m.joints; ++k) {
    std::string om, am;
    for (odm::Index c = 0; c < m.obs_per_joint; ++c) om += m.obs_mask(k, c) ? '1' : '.';
    for (odm::Index c = 0; c < m.act_per_joint; ++c) am += m.act_mask(k, c) ? '1' : '.';
    if (om.size() > 10)
      om = std::to_string(m.obs_mask.row(k).count()) + "/" + std::to_string(om.size());
    std::printf("  %-3td %-22s %-6td %-10s %s\n", k, m.joint_names[std::size_t(k)].c_str(),
                m.parent[std::size_t(k)], om.c_str(), am.c_str());
  }
}

template <class Env>
void run(Env& env, long steps, unsigned long seed) {
  print_morphology(env.morphology());
  const auto& m = env.morphology();
  std::mt19937_64 rng(seed);
  std::vector<double> action(std::size_t(m.flat_action_size()));
  env.reset(seed);
  long episodes = 0, diverged = 0;
  double last_return = 0;
  const auto t0 = std::chrono::steady_clock::now();
  for (long t = 0; t < steps; ++t) {
    for (std::size_t i = 0; i < action.size(); ++i) {
      const double lo = std::max(m.action_low[odm::Index(i)], -1.0);
      const double hi = std::min(m.action_high[odm::Index(i)], 1.0);
      action[i] = std::uniform_real_distribution<double>(lo, hi)(rng);
    }
    const auto& s = env.step(action);
    if (s.done()) {
      ++episodes;
      diverged += s.diverged;
      last_return = s.episode.episode_return;
      env.reset(seed + std::uint64_t(episodes));
    }
  }
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::printf(
      "random actions: %ld steps, %ld episodes ended (%ld diverged), last return %.3f, "
      "%.0f steps/s\n",
      steps, episodes, diverged, last_return, double(steps) / secs);
}

}  // namespace

int main(int argc, char** argv) {
  try {
    odm::examples::Cli cli(argc, argv, "env_info: print a body's morphology and step it randomly");
    const std::string body = cli.text("body", "hopper");
    const std::string unimal = cli.text("unimal", "");
    const long steps = cli.integer("steps", 2000, 0, 100000000);
    const long seed = cli.integer("seed", 0, 0, 1L << 40);
    if (!cli.finish()) return 0;
    if (!unimal.empty()) {
      auto env = odm::mujoco::make_unimal_env(unimal);
      run(env, steps, std::uint64_t(seed));
    } else {
      auto env = odm::mujoco::make_gym_env(body);
      run(env, steps, std::uint64_t(seed));
    }
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "env_info: %s\n", e.what());
    return 2;
  }
}
