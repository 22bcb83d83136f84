// The Gymnasium v4 bodies and tasks by name: "swimmer", "reacher", "hopper", "halfcheetah",
// "walker2d", "ant", "humanoid", "humanoid_standup", and "ant_no_contact_forces" (Ant-v4's default
// 27 observations; "ant" is the paper's 111), and "ragdoll", the paper's walker (ML-Agents'
// Walker rebuilt in MuJoCo, ragdoll_task.hpp). The MJCF files are ours (examples/mujoco/bodies/,
// written from the published body facts). No path is compiled in: the folder is found when the
// program runs (default_body_dir), or given.
#pragma once

#include <array>
#include <cstdlib>
#include <filesystem>
#include <functional>
#include <limits>
#include <memory>
#include <string>
#include <system_error>

#include "odm_mujoco/gym_tasks.hpp"
#include "odm_mujoco/ragdoll_task.hpp"

namespace odm::mujoco {

inline const std::array<const char*, 10>& gym_task_names() {
  static const std::array<const char*, 10> names = {
      "swimmer",  "reacher",          "hopper",                "halfcheetah", "walker2d", "ant",
      "humanoid", "humanoid_standup", "ant_no_contact_forces", "ragdoll"};
  return names;
}

// Where the body files are, looked up once per call (docs/design/0055):
//   1. $ODM_BODY_DIR, when set (it must then hold hopper.xml);
//   2. share/odm/bodies in the running program's folder or one of its ancestors (from
//      /proc/self/exe): an installed program finds <prefix>/share/odm/bodies from <prefix>/bin,
//      and a program in a build tree finds <build>/share/odm/bodies, where CMake copies them.
// So a program keeps working when it is installed, moved or run from any folder.
inline std::filesystem::path default_body_dir() {
  namespace fs = std::filesystem;
  auto holds_bodies = [](const fs::path& dir) {
    std::error_code ec;
    return fs::is_regular_file(dir / "hopper.xml", ec);
  };
  if (const char* env = std::getenv("ODM_BODY_DIR"); env != nullptr && *env != '\0') {
    if (!holds_bodies(env))
      throw ValueError(std::string("odm::mujoco: ODM_BODY_DIR='") + env +
                       "' is not a folder of body files (no hopper.xml in it)");
    return env;
  }
  std::error_code ec;
  const fs::path exe = fs::read_symlink("/proc/self/exe", ec);
  if (!ec)
    for (fs::path dir = exe.parent_path(); !dir.empty(); dir = dir.parent_path()) {
      if (holds_bodies(dir / "share" / "odm" / "bodies")) return dir / "share" / "odm" / "bodies";
      if (dir == dir.root_path()) break;
    }
  throw ValueError("odm::mujoco: no body files: ODM_BODY_DIR is not set and there is no "
                   "share/odm/bodies/hopper.xml beside or above the program (" +
                   (ec ? std::string("/proc/self/exe unreadable") : exe.string()) +
                   "); set ODM_BODY_DIR to a folder such as examples/mujoco/bodies");
}

// The MJCF file a task runs on (both humanoid tasks share one body, and both ant tasks).
inline std::filesystem::path gym_body_file(const std::string& task,
                                           const std::filesystem::path& dir = default_body_dir()) {
  const std::string body = task == "humanoid_standup"        ? "humanoid"
                           : task == "ant_no_contact_forces" ? "ant"
                                                             : task;
  return dir / (body + ".xml");
}

inline std::unique_ptr<Task> make_gym_task(const std::string& name) {
  const double inf = std::numeric_limits<double>::infinity();
  if (name == "hopper")
    return std::make_unique<PlanarWalkerTask>(GymTask::Spec{.name = "hopper",
                                                            .frame_skip = 4,
                                                            .max_steps = 1000,
                                                            .qpos_noise = 5e-3,
                                                            .qvel_noise = 5e-3},
                                              PlanarWalkerTask::Healthy{.z_low = 0.7,
                                                                        .z_high = inf,
                                                                        .angle_low = -0.2,
                                                                        .angle_high = 0.2,
                                                                        .state_bound = 100.0});
  if (name == "walker2d")
    return std::make_unique<PlanarWalkerTask>(
        GymTask::Spec{.name = "walker2d",
                      .frame_skip = 4,
                      .max_steps = 1000,
                      .qpos_noise = 5e-3,
                      .qvel_noise = 5e-3},
        PlanarWalkerTask::Healthy{
            .z_low = 0.8, .z_high = 2.0, .angle_low = -1.0, .angle_high = 1.0, .state_bound = inf});
  if (name == "halfcheetah")
    return std::make_unique<ForwardTask>(GymTask::Spec{.name = "halfcheetah",
                                                       .frame_skip = 5,
                                                       .max_steps = 1000,
                                                       .qpos_noise = 0.1,
                                                       .qvel_noise = 0.1,
                                                       .qvel_normal = true},
                                         /*first_obs_qpos=*/1, /*ctrl_weight=*/0.1);
  if (name == "swimmer")
    return std::make_unique<ForwardTask>(GymTask::Spec{.name = "swimmer",
                                                       .frame_skip = 4,
                                                       .max_steps = 1000,
                                                       .qpos_noise = 0.1,
                                                       .qvel_noise = 0.1},
                                         /*first_obs_qpos=*/2, /*ctrl_weight=*/1e-4);
  if (name == "reacher") return std::make_unique<ReacherTask>();
  if (name == "ragdoll") return std::make_unique<RagdollTask>();
  if (name == "ant") return std::make_unique<AntTask>(/*contact_forces=*/true);
  if (name == "ant_no_contact_forces") return std::make_unique<AntTask>(/*contact_forces=*/false);
  if (name == "humanoid") return std::make_unique<HumanoidTask>(HumanoidTask::Goal::walk);
  if (name == "humanoid_standup")
    return std::make_unique<HumanoidTask>(HumanoidTask::Goal::standup);
  std::string known;
  for (const char* n : gym_task_names()) known += std::string(known.empty() ? "" : ", ") + n;
  throw ValueError("odm::mujoco: unknown task '" + name + "' (known: " + known + ")");
}

// One environment copy; a fresh model is loaded.
inline MujocoEnv make_gym_env(const std::string& name,
                              const std::filesystem::path& dir = default_body_dir()) {
  auto task = make_gym_task(name);  // first, so an unknown name is reported as such
  return MujocoEnv(load_model(gym_body_file(name, dir)), std::move(task));
}

// A factory for VectorEnv: loads the model once; every copy shares it and owns its mjData.
inline std::function<MujocoEnv(Index)> gym_env_factory(
    const std::string& name, const std::filesystem::path& dir = default_body_dir()) {
  make_gym_task(name);
  ModelPtr model = load_model(gym_body_file(name, dir));
  return [model, name](Index) { return MujocoEnv(model, make_gym_task(name)); };
}

}  // namespace odm::mujoco
