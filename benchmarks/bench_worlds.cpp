// Unimal worlds (docs/design/0054): steps/s of one Unimal body on flat ground, variable terrain
// and obstacles, with the 1410-value height patch in every observation, and what the patch costs.
//
// BM_unimal_worlds: each iteration runs one burst of random-action steps (resets, and with them
// new worlds, included) on each world back to back, then samples the patch as many times as the
// VT burst stepped, at the VT copy's current state; thread CPU time, so other processes on the
// shared machine do not count and all four see the same conditions. Counters: steps/s per world,
// each world's ratio to flat ground, and `patch_%_of_vt_step` = patch time / VT step time x 100
// (target: under 20%).
// BM_unimal_worlds_vector/<world>: VectorEnv of 16 copies on 1 and 2 threads, bursts alternated
// (wall time, as bench_mujoco's BM_vector_speedup), steps/s of each and the speedup.
#include <benchmark/benchmark.h>

#include <algorithm>
#include <chrono>
#include <ctime>
#include <filesystem>
#include <random>
#include <vector>

#include "odm/env/vector_env.hpp"
#include "odm_mujoco/unimal.hpp"

namespace {

using namespace odm::mujoco;
using odm::Index;

struct ThreadClock {
  static std::chrono::nanoseconds now() {
    timespec ts{};
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
    return std::chrono::seconds(ts.tv_sec) + std::chrono::nanoseconds(ts.tv_nsec);
  }
};
inline std::chrono::nanoseconds process_cpu_time() {
  timespec ts{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return std::chrono::seconds(ts.tv_sec) + std::chrono::nanoseconds(ts.tv_nsec);
}

constexpr int kBurst = 500;

std::string first_unimal() {
  const std::filesystem::path dir = std::filesystem::path(ODM_DATA_DIR) / "unimal-100" / "xml";
  if (!std::filesystem::is_directory(dir)) return "";
  std::vector<std::string> files;
  for (const auto& e : std::filesystem::directory_iterator(dir))
    if (e.path().extension() == ".xml") files.push_back(e.path().string());
  std::sort(files.begin(), files.end());
  return files.empty() ? "" : files.front();
}

std::vector<double> random_actions(Index steps, Index n, unsigned seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(-1, 1);
  std::vector<double> a(std::size_t(steps * n));
  for (double& v : a) v = u(rng);
  return a;
}

// One copy on a world, stepping bursts of random actions; resets (new worlds) when episodes end.
struct Runner {
  MujocoEnv env;
  std::uint64_t episode = 0;
  int episodes = 0;
  Runner(const std::string& body, const char* world)
      : env(make_unimal_env(body, parse_world(world))) {
    env.reset(0);
  }
  double burst(const std::vector<double>& actions) {
    const Index n = env.morphology().flat_action_size();
    double sum = 0;
    for (int t = 0; t < kBurst; ++t) {
      const auto& s = env.step(std::span<const double>(actions.data() + t * n, std::size_t(n)));
      sum += s.reward;
      if (s.done()) env.reset(++episode), ++episodes;
    }
    return sum;
  }
};

void BM_unimal_worlds(benchmark::State& state, const std::string& body) {
  Runner flat(body, "flat"), vt(body, "vt"), obstacles(body, "obstacles");
  const std::vector<double> actions =
      random_actions(kBurst, flat.env.morphology().flat_action_size(), 11);
  auto& task = dynamic_cast<UnimalTask&>(vt.env.task());
  std::vector<double> patch(kPatchSize);
  std::chrono::nanoseconds t_flat{}, t_vt{}, t_obs{}, t_patch{};
  for (auto _ : state) {
    auto t0 = ThreadClock::now();
    benchmark::DoNotOptimize(flat.burst(actions));
    auto t1 = ThreadClock::now();
    benchmark::DoNotOptimize(vt.burst(actions));
    auto t2 = ThreadClock::now();
    benchmark::DoNotOptimize(obstacles.burst(actions));
    auto t3 = ThreadClock::now();
    const mjData* d = vt.env.data();
    const double* xm = d->xmat + 9;
    for (int t = 0; t < kBurst; ++t) {
      task.patch().sample(task.height_map(), d->xpos[3] + 1e-3 * t, d->xpos[4],
                          std::atan2(xm[3], xm[0]) + 1e-3 * t, patch);
      benchmark::DoNotOptimize(patch.data());
    }
    auto t4 = ThreadClock::now();
    t_flat += t1 - t0, t_vt += t2 - t1, t_obs += t3 - t2, t_patch += t4 - t3;
  }
  const double steps = double(state.iterations()) * kBurst;
  auto rate = [&](std::chrono::nanoseconds t) {
    return steps / std::chrono::duration<double>(t).count();
  };
  state.counters["flat_steps/s"] = rate(t_flat);
  state.counters["vt_steps/s"] = rate(t_vt);
  state.counters["obstacles_steps/s"] = rate(t_obs);
  state.counters["vt_vs_flat"] = rate(t_vt) / rate(t_flat);
  state.counters["obstacles_vs_flat"] = rate(t_obs) / rate(t_flat);
  state.counters["patch_us"] = std::chrono::duration<double, std::micro>(t_patch).count() / steps;
  state.counters["patch_%_of_vt_step"] = 100.0 * double(t_patch.count()) / double(t_vt.count());
  state.counters["patch_%_of_obstacles_step"] =
      100.0 * double(t_patch.count()) / double(t_obs.count());
  state.counters["episodes_flat"] = flat.episodes;
  state.counters["episodes_vt"] = vt.episodes;
  state.counters["episodes_obstacles"] = obstacles.episodes;
}

void BM_unimal_worlds_vector(benchmark::State& state, const std::string& body, const char* world) {
  constexpr Index kCopies = 16;
  constexpr int kVectorBurst = 20;
  auto make = unimal_env_factory(body, parse_world(world));
  odm::env::VectorEnv<MujocoEnv> one(make, kCopies, 1), two(make, kCopies, 2);
  one.reset(0);
  two.reset(0);
  const Index n = one.morphology().flat_action_size();
  const std::vector<double> values = random_actions(kCopies, n, 5);
  odm::RowMatrix<double> a(kCopies, n);
  std::copy(values.begin(), values.end(), a.data());
  std::chrono::steady_clock::duration t1{}, t2{};
  std::chrono::nanoseconds cpu2{};
  for (auto _ : state) {
    const auto start = std::chrono::steady_clock::now();
    for (int i = 0; i < kVectorBurst; ++i) one.step(a);
    const auto middle = std::chrono::steady_clock::now();
    const auto cpu_middle = process_cpu_time();
    for (int i = 0; i < kVectorBurst; ++i) two.step(a);
    const auto end = std::chrono::steady_clock::now();
    cpu2 += process_cpu_time() - cpu_middle;
    t1 += middle - start;
    t2 += end - middle;
  }
  const double steps = double(state.iterations()) * kVectorBurst * kCopies;
  state.counters["steps/s_1_thread"] = steps / std::chrono::duration<double>(t1).count();
  state.counters["steps/s_2_threads"] = steps / std::chrono::duration<double>(t2).count();
  state.counters["speedup"] = double(t1.count()) / double(t2.count());
  state.counters["cores_used_2_threads"] =
      std::chrono::duration<double>(cpu2).count() / std::chrono::duration<double>(t2).count();
}

const bool registered = [] {
  const std::string body = first_unimal();
  if (body.empty()) return false;
  benchmark::RegisterBenchmark("BM_unimal_worlds", BM_unimal_worlds, body)
      ->Unit(benchmark::kMillisecond)
      ->UseRealTime();
  for (const char* w : {"flat", "vt", "obstacles"})
    benchmark::RegisterBenchmark((std::string("BM_unimal_worlds_vector/") + w).c_str(),
                                 BM_unimal_worlds_vector, body, w)
        ->Unit(benchmark::kMillisecond)
        ->UseRealTime();
  return true;
}();

}  // namespace

#include "bench_main.hpp"
