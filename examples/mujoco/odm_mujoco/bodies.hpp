// The Gymnasium v4 bodies and tasks by name: "swimmer", "reacher", "hopper", "halfcheetah",
// "walker2d", "ant", "humanoid", "humanoid_standup", and "ant_no_contact_forces" (Ant-v4's default
// 27 observations; "ant" is the paper's 111). The MJCF files are ours
// (examples/mujoco/bodies/, written from the published body facts); the directory defaults to the
// source tree's and can be given.
#pragma once

#include <array>
#include <filesystem>
#include <functional>
#include <limits>
#include <memory>
#include <string>

#include "odm_mujoco/gym_tasks.hpp"

#ifndef ODM_MUJOCO_BODY_DIR
#define ODM_MUJOCO_BODY_DIR "examples/mujoco/bodies"
#endif

namespace odm::mujoco {

inline const std::array<const char*, 9>& gym_task_names() {
  static const std::array<const char*, 9> names = {
      "swimmer", "reacher",  "hopper",           "halfcheetah",          "walker2d",
      "ant",     "humanoid", "humanoid_standup", "ant_no_contact_forces"};
  return names;
}

inline std::filesystem::path default_body_dir() { return ODM_MUJOCO_BODY_DIR; }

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
