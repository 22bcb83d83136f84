// The bodies the example programs run, by name, in one place: the pure C++ planar reachers and,
// when examples/mujoco is built (ODM_EXAMPLES_MUJOCO), the Gymnasium v4 MuJoCo bodies and Unimal
// MJCF files ("unimal:<path>", on a task other than flat ground "unimal:<path>|vt" or
// "unimal:<path>|obstacles:count=20"; a bare name is looked up as unimal_files.hpp says).
//
//   examples::with_body("hopper", [&]<class E>(const examples::Body<E>& body) { ... });
//
// with_body() dispatches once on the name and calls the generic lambda with the environment type,
// so a program has one instantiation per environment type (PlanarReacher, MujocoEnv) and no
// per-step indirection.
#pragma once

#include <filesystem>
#include <functional>
#include <stdexcept>
#include <string>

#include "odm/env/normalize_observation.hpp"
#include "odm/env/planar_reacher.hpp"
#include "odm/env/scale_reward.hpp"
#include "odm/env/time_limit.hpp"
#include "odm/env/vector_env.hpp"
#include "odm/io/durable_file.hpp"
#include "unimal_files.hpp"
#ifdef ODM_EXAMPLES_MUJOCO
#include "odm_mujoco/bodies.hpp"
#include "odm_mujoco/unimal.hpp"
#endif

namespace odm::examples {

using Reacher = env::TimeLimit<env::PlanarReacher>;

// A body a program can run: the name its checkpoints record, and how to make copy i.
template <class E>
struct Body {
  std::string name;
  std::function<E(Index)> make;
};

inline constexpr const char* kUnimalPrefix = "unimal:";  // body name of a Unimal file
inline constexpr char kTaskSeparator = '|';               // then its task, unless flat

// A Unimal body name's file and task ("flat" when it names none).
inline std::pair<std::string, std::string> unimal_file_and_task(const std::string& name) {
  std::string rest = name.substr(std::string(kUnimalPrefix).size());
  const std::size_t bar = rest.rfind(kTaskSeparator);
  if (bar == std::string::npos) return {rest, "flat"};
  return {rest.substr(0, bar), rest.substr(bar + 1)};
}

// Short names for run folders and titles: "unimal-<stem>" (then "-vt" or "-obstacles") or the
// body's own name.
inline std::string body_label(const std::string& name) {
  if (!name.starts_with(kUnimalPrefix)) return name;
  const auto [file, task] = unimal_file_and_task(name);
  const std::string kind = task.substr(0, task.find(':'));
  return "unimal-" + std::filesystem::path(file).stem().string() + (kind == "flat" ? "" : "-" + kind);
}

// "reacher2" .. "reacher8", with "_passive" for the masked variant (last joint unactuated).
inline bool reacher_config(const std::string& name, env::PlanarReacherConfig& config) {
  std::string rest = name;
  if (rest.ends_with("_passive")) config.passive_wrist = true, rest.resize(rest.size() - 8);
  if (rest.size() == 8 && rest.starts_with("reacher") && rest[7] >= '2' && rest[7] <= '8') {
    config.links = rest[7] - '0';
    return true;
  }
  return false;
}

inline std::string known_bodies() {
  std::string known = "reacher2 .. reacher8, each also as reacherN_passive";
#ifdef ODM_EXAMPLES_MUJOCO
  for (const char* n : mujoco::gym_task_names()) known += std::string(", ") + n;
  known += "; or --unimal <file.xml>";
#else
  known += "; the MuJoCo bodies need the program built with examples/mujoco (libmujoco-dev)";
#endif
  return known;
}

// The body name for --body / --unimal (exactly one of them, or neither: reacher2) and --task
// (Unimal bodies only: flat, vt or obstacles, optionally with settings, docs/design/0054).
inline std::string body_name(const std::string& body_flag, const std::string& unimal_flag,
                             const std::string& task_flag = "flat") {
  if (!unimal_flag.empty() && !body_flag.empty())
    throw std::invalid_argument("give --body or --unimal, not both");
  const std::string task = task_flag.empty() ? "flat" : task_flag;
  if (task != "flat" && unimal_flag.empty())
    throw std::invalid_argument("--task " + printable(task) +
                                ": tasks are for Unimal bodies (--unimal <file>); --body " +
                                (body_flag.empty() ? "reacher2" : printable(body_flag)) + " has its own");
  if (!unimal_flag.empty()) {
    const std::string file = find_unimal_file(unimal_flag);
    if (file.find(kTaskSeparator) != std::string::npos)
      throw std::invalid_argument("--unimal " + printable(file) + ": a path with '|' cannot be named");
#ifdef ODM_EXAMPLES_MUJOCO
    try {
      (void)mujoco::parse_world(task);  // a bad task is refused here, naming the setting
    } catch (const ValueError& e) {
      throw std::invalid_argument(std::string("--task: ") + e.what());
    }
#endif
    return kUnimalPrefix + file + (task == "flat" ? "" : std::string(1, kTaskSeparator) + task);
  }
  return body_flag.empty() ? "reacher2" : body_flag;
}

// Calls f(Body<E>) with the environment type the name selects; f's result is returned.
template <class F>
int with_body(const std::string& name, F&& f) {
  if (env::PlanarReacherConfig config; reacher_config(name, config))
    return f(Body<Reacher>{name, [config](Index) { return Reacher(env::PlanarReacher{config}, 50); }});
  if (name.starts_with(kUnimalPrefix)) {
    const auto [file, task] = unimal_file_and_task(name);
#ifdef ODM_EXAMPLES_MUJOCO
    if (const std::string why = io::unreadable_reason(file); !why.empty())
      throw std::invalid_argument(
          "--unimal: " + why +
          (std::filesystem::path(file).has_parent_path()
               ? std::string()
               : std::string(" (a name alone is looked up in ") + kUnimalSearchText + ")"));
    return f(Body<mujoco::MujocoEnv>{name, mujoco::unimal_env_factory(file, mujoco::parse_world(task))});
#else
    throw std::invalid_argument("--unimal " + file + ": this program was built without MuJoCo");
#endif
  }
#ifdef ODM_EXAMPLES_MUJOCO
  for (const char* n : mujoco::gym_task_names())
    if (name == n) return f(Body<mujoco::MujocoEnv>{name, mujoco::gym_env_factory(name)});
#endif
  throw std::invalid_argument("--body: unknown body '" + printable(name) + "' (known: " +
                              known_bodies() + ")");
}

// A body's vector environment and its two normalisers (observation, then reward), as PPO trains
// on it (SB3's VecNormalize order).
template <class E>
struct NormalizedEnvs {
  using Vec = env::VectorEnv<E>;
  using ObsNorm = env::NormalizeObservation<Vec>;
  using RewardNorm = env::ScaleReward<ObsNorm>;
  NormalizedEnvs(const Body<E>& body, Index copies, int threads, double gamma, double clip)
      : raw(body.make, copies, threads), obs(raw, clip), reward(obs, gamma, clip) {}
  Vec raw;
  ObsNorm obs;
  RewardNorm reward;
};

}  // namespace odm::examples
