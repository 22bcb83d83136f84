// `odm render`: plays a checkpoint's policy (or the Random baseline) on a MuJoCo body, headless,
// and writes the pictures: a PNG at each key second (default 1..5, as the paper's figure of
// frames), the key frames side by side in keyframes.png, and video.mp4 through ffmpeg.
//
//   odm render --checkpoint runs/hopper/checkpoint.safetensors            -> runs/hopper/render/
//   odm render --body hopper --algo random --out pictures/random-hopper
//
// One copy of the body runs for --seconds of simulated time at the body's control step; an
// episode that ends before then starts again (autoreset), as in evaluation. Needs the program
// built with OSMesa (ODM_EXAMPLES_RENDER); otherwise it refuses with the reason.
// docs/design/0065.
#pragma once

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <type_traits>
#include <filesystem>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include <unistd.h>

#include "../common/bodies.hpp"
#include "../common/cli.hpp"
#include "../common/png.hpp"
#include "eval_command.hpp"
#ifdef ODM_EXAMPLES_RENDER
#include "odm_mujoco/offscreen_renderer.hpp"
#endif

namespace odm::examples {

// The key seconds: "1,2,3,4,5".
inline std::vector<double> key_seconds(const std::string& text, double seconds) {
  std::vector<double> keys;
  std::stringstream in(text);
  for (std::string item; std::getline(in, item, ',');) {
    char* end = nullptr;
    const double t = std::strtod(item.c_str(), &end);
    if (item.empty() || *end != '\0' || !(t >= 0 && t <= seconds))
      throw std::invalid_argument("--keyframes: '" + printable(item) + "' is not a second in [0, --seconds " +
                                  json_number(seconds) + "]");
    keys.push_back(t);
  }
  return keys;
}

// ffmpeg on PATH, or "".
inline std::string find_ffmpeg() {
  const char* path = std::getenv("PATH");
  std::stringstream dirs(path ? path : "");
  for (std::string d; std::getline(dirs, d, ':');) {
    const std::filesystem::path p = std::filesystem::path(d.empty() ? "." : d) / "ffmpeg";
    std::error_code ec;
    if (std::filesystem::is_regular_file(p, ec) && access(p.c_str(), X_OK) == 0) return p.string();
  }
  return "";
}

inline int render(int argc, char** argv) {
  Cli cli(argc, argv, "odm render: play a checkpoint (or Random) on a MuJoCo body and write key frames "
                      "(PNG) and a video (mp4, through ffmpeg)");
  const std::string checkpoint = cli.text("checkpoint", "");
  const std::string algo = cli.text("algo", "ppo");
  const std::string body_flag = cli.text("body", ""), unimal = cli.text("unimal", "");
  const std::string task = cli.text("task", "flat");
  std::string body = body_flag.empty() && unimal.empty() ? "" : body_name(body_flag, unimal, task);
  const double seconds = cli.real("seconds", 5, 0.01, 3600);
  const std::vector<double> keys = key_seconds(cli.text("keyframes", "1,2,3,4,5"), seconds);
  const long width = cli.integer("width", 640, 16, 4096), height = cli.integer("height", 480, 16, 4096);
  const std::string camera = cli.text("camera", "");
  const long seed = cli.integer("seed", 12345, 0, 1L << 62);
  const bool stochastic = cli.on("stochastic", "sample actions instead of taking the mean");
  const bool no_video = cli.on("no-video", "key frames only; no mp4, no ffmpeg needed");
  const std::string out_flag = cli.text("out", "");
  if (!cli.finish()) return 0;
#ifndef ODM_EXAMPLES_RENDER
  (void)checkpoint, (void)algo, (void)seconds, (void)width, (void)height, (void)seed, (void)stochastic,
      (void)no_video, (void)out_flag;
  throw std::invalid_argument("this odm was built without rendering: it needs MuJoCo and OSMesa at "
                              "configure time (Debian: apt install libmujoco-dev libosmesa6-dev; "
                              "cmake -DODM_BUILD_RENDER=ON)");
#else
  if (!no_video && (width % 2 || height % 2))
    throw std::invalid_argument("--width/--height: " + std::to_string(width) + " x " + std::to_string(height) +
                                "; the mp4 (yuv420p) needs both even");
  const std::string ffmpeg = no_video ? "" : find_ffmpeg();
  if (!no_video && ffmpeg.empty())
    throw std::invalid_argument("ffmpeg is not on PATH: the mp4 needs it (Debian: apt install ffmpeg); "
                                "pass --no-video for the key frames alone");
  play(algo, checkpoint, body, 1, 1, [&](const auto&, auto& raw, auto& env, auto& agent) {
    using E = std::decay_t<decltype(raw.environment(0))>;
    if constexpr (!std::is_same_v<E, mujoco::MujocoEnv>) {
      throw std::invalid_argument("odm render draws MuJoCo bodies; '" + body + "' is not one (known: " +
                                  known_bodies() + ")");
    } else {
      const std::string out = !out_flag.empty() ? out_flag
          : !checkpoint.empty() ? (std::filesystem::path(checkpoint).parent_path() / "render").string()
          : "runs/render-" + body_label(body);
      mujoco::MujocoEnv& copy = raw.environment(0);
      mujoco::OffscreenRenderer renderer(copy.model(), int(width), int(height), camera);
      std::filesystem::create_directories(out);
      const double dt = copy.dt();
      const long frames = std::lround(seconds / dt);
      const double fps = 1 / dt;
      FILE* video = nullptr;
      const std::string mp4 = (std::filesystem::path(out) / "video.mp4").string();
      if (!no_video) {  // raw RGB frames on ffmpeg's stdin; H.264 at the body's control rate
        const std::string cmd = "'" + ffmpeg + "' -loglevel error -y -f rawvideo -pix_fmt rgb24 -s " +
            std::to_string(width) + "x" + std::to_string(height) + " -framerate " + json_number(fps) +
            " -i - -pix_fmt yuv420p -vcodec libx264 '" + mp4 + "'";
        video = popen(cmd.c_str(), "w");
        if (video == nullptr) throw IoError("could not start ffmpeg (" + cmd + ")");
      }
      std::vector<long> key_steps;
      for (double t : keys) key_steps.push_back(std::lround(t / dt));
      std::vector<unsigned char> strip(std::size_t(width) * std::size_t(height) * 3 * keys.size());
      std::mt19937_64 rng{std::uint64_t(seed)};
      RowMatrix<double> actions;
      long episodes_ended = 0;
      std::string returns;  // of the episodes that ended, one decimal
      env.reset(std::uint64_t(seed));
      for (long step = 0; step <= frames; ++step) {  // frame `step` shows time step * dt
        if (step > 0) {
          agent.act(env.flat_observations(), rng, algo != "random" && !stochastic, actions);
          rl::clip_to_bounds(env.morphology(), actions);
          env.step(actions);
          if (raw.done(0)) {
            ++episodes_ended;
            returns += (returns.empty() ? "" : ", ") + json_number(std::round(raw.episode(0).episode_return * 10) / 10);
          }
        }
        // A new episode on VT has new heights in the model: the renderer's copy follows.
        if (step == 0 || raw.done(0)) renderer.follow_world(copy.model());
        const std::vector<unsigned char>& rgb = renderer.render(copy.data());
        if (video && std::fwrite(rgb.data(), 1, rgb.size(), video) != rgb.size()) {
          pclose(video);
          throw IoError("ffmpeg stopped taking frames (writing " + mp4 + ")");
        }
        for (std::size_t k = 0; k < keys.size(); ++k) {
          if (key_steps[k] != step) continue;
          char name[64];
          std::snprintf(name, sizeof name, "frame-%06.2fs.png", keys[k]);
          write_png((std::filesystem::path(out) / name).string(), rgb, int(width), int(height));
          const std::size_t row = std::size_t(width) * 3;
          for (long y = 0; y < height; ++y)
            std::copy_n(rgb.data() + std::size_t(y) * row, row,
                        strip.data() + (std::size_t(y) * keys.size() + k) * row);
        }
      }
      if (!keys.empty())
        write_png((std::filesystem::path(out) / "keyframes.png").string(), strip,
                  int(width * long(keys.size())), int(height));
      if (video && pclose(video) != 0) throw IoError("ffmpeg failed writing " + mp4 + " (see its message above)");
      if (episodes_ended > 0)
        std::printf("%ld episodes ended and started again (returns %s)\n", episodes_ended, returns.c_str());
      std::printf("%s on %s: %.2f s (%ld steps of %.4f s), %zu key frames%s -> %s\n", algo.c_str(), body.c_str(),
                  double(frames) * dt, frames, dt, keys.size(), no_video ? "" : " and video.mp4", out.c_str());
    }
  });
  return 0;
#endif
}

}  // namespace odm::examples
