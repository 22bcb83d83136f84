// MuJoCo adapter throughput against raw mj_step on the same model, in the same run.
//
// BM_adapter_vs_raw/<body>: the adapter (MujocoEnv::step: action check, ctrl, frame_skip x
// mj_step with the divergence watch, contact forces where the task needs them, observation,
// reward, termination, resets) against a bare loop that sets ctrl and calls mj_step frame_skip
// times. Both follow the identical trajectory: a first, untimed pass records where the adapter's
// episodes start and the state each starts from, and the raw loop copies those states in at the
// same steps. Each iteration times one burst of each back to back (thread CPU time, so other
// processes on the machine do not count), so both see the same cache and frequency conditions;
// `overhead_%` = (adapter time / raw time - 1) x 100. Target (issue 4, item 7): < 10%.
// `overhead_vs_physics_%` compares with raw mj_step plus the mj_rnePostConstraint that ant and
// humanoid need for their contact forces (Gymnasium v4 calls it on every step too).
//
// The ragdoll's raw loop cannot follow its trajectory (its actions are PD targets and
// strengths, not motor commands): its overhead is against physics of a similar motion only.
//
// BM_vector_speedup/<body>: VectorEnv of 16 copies on 1 and on 2 threads, bursts alternated;
// `speedup` = time(1 thread) / time(2 threads). Target: >= 1.8.
#include <benchmark/benchmark.h>

#include <algorithm>
#include <chrono>
#include <ctime>
#include <filesystem>
#include <random>
#include <vector>

#include "odm/env/vector_env.hpp"
#include "odm_mujoco/bodies.hpp"
#include "odm_mujoco/unimal.hpp"

namespace {

using namespace odm::mujoco;
using odm::Index;
using Clock = std::chrono::steady_clock;

inline std::chrono::nanoseconds process_cpu_time() {
  timespec ts{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return std::chrono::seconds(ts.tv_sec) + std::chrono::nanoseconds(ts.tv_nsec);
}

// CPU time of the calling thread: on this shared 2-core machine wall time also counts the time
// other processes hold the core, which is noise for a one-thread comparison.
struct ThreadClock {
  using duration = std::chrono::nanoseconds;
  static duration now() {
    timespec ts{};
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
    return std::chrono::seconds(ts.tv_sec) + std::chrono::nanoseconds(ts.tv_nsec);
  }
};

constexpr int kBurst = 500;  // environment steps per timed burst

std::function<MujocoEnv(Index)> factory(const std::string& body) {
  if (body.size() > 4 && body.substr(body.size() - 4) == ".xml") return unimal_env_factory(body);
  return gym_env_factory(body);
}

std::vector<double> random_actions(Index steps, Index n, unsigned seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(-1, 1);
  std::vector<double> a(std::size_t(steps * n));
  for (double& v : a) v = u(rng);
  return a;
}

// The state an episode starts from, and the step at which it starts.
struct EpisodeStart {
  int step;
  std::vector<double> qpos, qvel, act, warmstart;
};

void BM_adapter_vs_raw(benchmark::State& state, const std::string& body) {
  MujocoEnv env = factory(body)(0);
  const mjModel* m = env.model();
  const Index n = env.morphology().flat_action_size();
  const int skip = env.task().frame_skip();
  const std::vector<double> actions = random_actions(kBurst, n, 11);
  auto action = [&](int t) {
    return std::span<const double>(actions.data() + t * n, std::size_t(n));
  };
  // Untimed pass: where the adapter's episodes start within a burst (from reset(0)).
  std::vector<EpisodeStart> starts;
  auto record = [&](int t) {
    const mjData* d = env.data();
    starts.push_back({t,
                      {d->qpos, d->qpos + m->nq},
                      {d->qvel, d->qvel + m->nv},
                      {d->act, d->act + m->na},
                      {d->qacc_warmstart, d->qacc_warmstart + m->nv}});
  };
  auto run_adapter = [&](bool recording) {
    env.reset(0);
    if (recording) record(0);
    std::uint64_t episode = 0;
    double sum = 0;
    for (int t = 0; t < kBurst; ++t) {
      const auto& s = env.step(action(t));
      sum += s.reward;
      if (s.done()) {
        env.reset(++episode);
        if (recording) record(t + 1);
      }
    }
    return sum;
  };
  run_adapter(true);
  // The adapter's final state, to check the raw loop really followed the same trajectory.
  const std::vector<double> final_qpos(env.data()->qpos, env.data()->qpos + m->nq);
  DataPtr raw(mj_makeData(m));
  // with_contact_forces: also mj_rnePostConstraint once per environment step, as Gymnasium v4's
  // MujocoEnv.do_simulation does on every step (it fills cfrc_ext for ant and humanoid).
  auto run_raw = [&](bool with_contact_forces) {
    mjData* d = raw.get();
    std::size_t next = 0;
    for (int t = 0; t < kBurst; ++t) {
      if (next < starts.size() && starts[next].step == t) {
        const EpisodeStart& e = starts[next++];
        std::copy(e.qpos.begin(), e.qpos.end(), d->qpos);
        std::copy(e.qvel.begin(), e.qvel.end(), d->qvel);
        std::copy(e.act.begin(), e.act.end(), d->act);
        std::copy(e.warmstart.begin(), e.warmstart.end(), d->qacc_warmstart);
      }
      const auto a = action(t);
      // The first nu actions as motor commands: the ragdoll's 39 actions are 26 targets and 13
      // strengths its PD law turns into torques, so for it this loop is the physics of a similar
      // motion, not the same one (same_trajectory = 0).
      for (int i = 0; i < m->nu; ++i) d->ctrl[i] = a[std::size_t(i)];
      for (int k = 0; k < skip; ++k) mj_step(m, d);
      if (with_contact_forces) mj_rnePostConstraint(m, d);
    }
    return d->qpos[0];
  };
  const bool contact = env.task().needs_contact_forces();
  ThreadClock::duration adapter{}, bare{}, gymnasium{};
  for (auto _ : state) {
    const auto t0 = ThreadClock::now();
    benchmark::DoNotOptimize(run_adapter(false));
    const auto t1 = ThreadClock::now();
    benchmark::DoNotOptimize(run_raw(false));
    const auto t2 = ThreadClock::now();
    benchmark::DoNotOptimize(run_raw(contact));
    const auto t3 = ThreadClock::now();
    adapter += t1 - t0;
    bare += t2 - t1;
    gymnasium += t3 - t2;
  }
  const double steps = double(state.iterations()) * kBurst;
  const double ta = std::chrono::duration<double>(adapter).count();
  const double tr = std::chrono::duration<double>(bare).count();
  state.counters["adapter_steps/s"] = steps / ta;
  state.counters["raw_steps/s"] = steps / tr;  // environment steps = frame_skip mj_steps each
  state.counters["overhead_%"] = (ta / tr - 1) * 100;
  // Against the physics Gymnasium's step does (mj_step x frame_skip + mj_rnePostConstraint).
  state.counters["overhead_vs_physics_%"] =
      (ta / std::chrono::duration<double>(gymnasium).count() - 1) * 100;
  state.counters["episodes/burst"] = double(starts.size());
  // 1 when the raw loop ended where the adapter did (bit for bit), so both timed the same work.
  state.counters["same_trajectory"] =
      std::equal(final_qpos.begin(), final_qpos.end(), raw->qpos) ? 1.0 : 0.0;
}

void BM_vector_speedup(benchmark::State& state, const std::string& body) {
  constexpr Index kCopies = 16;
  constexpr int kVectorBurst = 20;
  auto make = factory(body);
  odm::env::VectorEnv<MujocoEnv> one(make, kCopies, 1), two(make, kCopies, 2);
  one.reset(0);
  two.reset(0);
  const Index n = one.morphology().flat_action_size();
  const std::vector<double> values = random_actions(kCopies, n, 5);
  odm::RowMatrix<double> a(kCopies, n);
  std::copy(values.begin(), values.end(), a.data());
  Clock::duration t1{}, t2{};
  std::chrono::nanoseconds cpu2{};
  for (auto _ : state) {
    const auto start = Clock::now();
    for (int i = 0; i < kVectorBurst; ++i) one.step(a);
    const auto middle = Clock::now();
    const auto cpu_middle = process_cpu_time();
    for (int i = 0; i < kVectorBurst; ++i) two.step(a);
    const auto end = Clock::now();
    cpu2 += process_cpu_time() - cpu_middle;
    t1 += middle - start;
    t2 += end - middle;
  }
  const double steps = double(state.iterations()) * kVectorBurst * kCopies;
  state.counters["speedup"] = double(t1.count()) / double(t2.count());
  state.counters["steps/s_1_thread"] = steps / std::chrono::duration<double>(t1).count();
  state.counters["steps/s_2_threads"] = steps / std::chrono::duration<double>(t2).count();
  // Cores this process got while running 2 threads (CPU time / wall time): below 2 the machine
  // was busy with other work and the speedup above is bounded by it, not by the VectorEnv.
  state.counters["cores_used_2_threads"] =
      std::chrono::duration<double>(cpu2).count() / std::chrono::duration<double>(t2).count();
}

// The first Unimal-100 body (by name), or "" when the data folder is absent.
std::string first_unimal() {
  const std::filesystem::path dir = std::filesystem::path(ODM_DATA_DIR) / "unimal-100" / "xml";
  if (!std::filesystem::is_directory(dir)) return "";
  std::vector<std::string> files;
  for (const auto& e : std::filesystem::directory_iterator(dir))
    if (e.path().extension() == ".xml") files.push_back(e.path().string());
  std::sort(files.begin(), files.end());
  return files.empty() ? "" : files.front();
}

const bool registered = [] {
  std::vector<std::pair<std::string, std::string>> bodies = {
      {"hopper", "hopper"}, {"ant", "ant"}, {"humanoid", "humanoid"}, {"ragdoll", "ragdoll"}};
  const std::string unimal = first_unimal();
  if (!unimal.empty()) bodies.emplace_back("unimal", unimal);
  for (const auto& [label, body] : bodies) {
    benchmark::RegisterBenchmark(("BM_adapter_vs_raw/" + label).c_str(), BM_adapter_vs_raw, body)
        ->Unit(benchmark::kMillisecond)
        ->UseRealTime();
    benchmark::RegisterBenchmark(("BM_vector_speedup/" + label).c_str(), BM_vector_speedup, body)
        ->Unit(benchmark::kMillisecond)
        ->UseRealTime();
  }
  return true;
}();

}  // namespace

#include "bench_main.hpp"
