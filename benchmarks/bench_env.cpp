// VectorEnv throughput: steps/s of 16 copies of the pure C++ PlanarReacher (8 links) on 1 and 2
// threads, with a frame skip that makes one environment step cost tens of microseconds, like a
// MuJoCo step of a Gymnasium body (a hopper step at frame skip 4 with RK4 is about 65 us here).
//
// The target (issue 4, item 7) is a ratio: 2 threads reach at least 1.8x one thread.
// BM_vector_env_speedup measures that ratio directly: each iteration alternates a burst of steps on
// a 1-thread and a 2-thread VectorEnv, so both see the same machine load, and reports
// `speedup` = time(1 thread) / time(2 threads), and `ideal_speedup`, the same work split over two
// plain threads that synchronise only once per burst: what the machine allows at that moment (on
// a shared machine it can be far below 2). BM_vector_env/<threads> give the plain rates.
// BM_single_step gives the cost of one environment step (what the frame skip buys), and
// BM_vector_env_cheap_body/<threads> the default body, whose steps are too cheap to split: there
// the pool's dispatch cost shows.
#include <benchmark/benchmark.h>

#include <chrono>
#include <random>
#include <span>
#include <thread>
#include <vector>

#include "odm/env/clip_action.hpp"
#include "odm/env/planar_reacher.hpp"
#include "odm/env/time_limit.hpp"
#include "odm/env/vector_env.hpp"

namespace {

using namespace odm::env;
using odm::Index;
using odm::RowMatrix;
using Body = ClipAction<TimeLimit<PlanarReacher>>;
constexpr Index kCopies = 16;
constexpr int kFrameSkip = 1000;

Body make_body(Index) {
  PlanarReacherConfig c;
  c.links = 8;
  c.frame_skip = kFrameSkip;
  c.timestep = 0.02 / kFrameSkip;  // the same 0.02 s per step as the default body
  return Body(TimeLimit<PlanarReacher>(PlanarReacher(c), 50));
}

RowMatrix<double> random_actions(Index rows, Index cols) {
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> u(-1.2, 1.2);
  RowMatrix<double> a(rows, cols);
  for (Index i = 0; i < a.size(); ++i) a.data()[i] = u(rng);
  return a;
}

void BM_single_step(benchmark::State& state) {
  Body env = make_body(0);
  env.reset(0);
  const RowMatrix<double> a = random_actions(1, env.morphology().flat_action_size());
  const std::span<const double> action(a.data(), std::size_t(a.size()));
  for (auto _ : state) {
    const Step& s = env.step(action);
    if (s.done()) env.reset(1);
    benchmark::DoNotOptimize(s.reward);
  }
  state.SetItemsProcessed(state.iterations());
}

void BM_vector_env(benchmark::State& state) {
  VectorEnv<Body> v(make_body, kCopies, int(state.range(0)));
  v.reset(0);
  const RowMatrix<double> a = random_actions(kCopies, v.morphology().flat_action_size());
  for (int i = 0; i < 5; ++i) v.step(a);
  for (auto _ : state) {
    v.step(a);
    benchmark::DoNotOptimize(v.rewards().data());
  }
  state.SetItemsProcessed(state.iterations() * kCopies);  // environment steps
}

// The default 2-link body (frame skip 2, well under a microsecond a step): what dispatch costs.
void BM_vector_env_cheap_body(benchmark::State& state) {
  using Cheap = TimeLimit<PlanarReacher>;
  VectorEnv<Cheap> v([](Index) { return Cheap(PlanarReacher{}, 50); }, kCopies,
                     int(state.range(0)));
  v.reset(0);
  const RowMatrix<double> a = random_actions(kCopies, v.morphology().flat_action_size());
  for (auto _ : state) {
    v.step(a);
    benchmark::DoNotOptimize(v.rewards().data());
  }
  state.SetItemsProcessed(state.iterations() * kCopies);
}

// Steps `envs` for `steps` steps with no synchronisation at all (the ideal split of the work).
void free_run(std::vector<Body>& envs, const RowMatrix<double>& a, int steps) {
  const std::size_t na = std::size_t(a.cols());
  for (int t = 0; t < steps; ++t)
    for (std::size_t i = 0; i < envs.size(); ++i) {
      const Step& s = envs[i].step(std::span<const double>(a.data() + i * na, na));
      if (s.done()) envs[i].reset(std::uint64_t(t));
    }
}

void BM_vector_env_speedup(benchmark::State& state) {
  VectorEnv<Body> one(make_body, kCopies, 1), two(make_body, kCopies, 2);
  one.reset(0);
  two.reset(0);
  const RowMatrix<double> a = random_actions(kCopies, one.morphology().flat_action_size());
  // The peer that shows what the machine allows: the same copies split over two plain threads
  // that never synchronise until the end of the burst.
  std::vector<Body> half0, half1;
  for (Index i = 0; i < kCopies; ++i) (i < kCopies / 2 ? half0 : half1).push_back(make_body(i));
  for (Body& b : half0) b.reset(0);
  for (Body& b : half1) b.reset(0);
  using Clock = std::chrono::steady_clock;
  Clock::duration t1{}, t2{}, ideal{};
  constexpr int kBurst = 20;
  for (auto _ : state) {
    const auto start = Clock::now();
    for (int i = 0; i < kBurst; ++i) one.step(a);
    const auto middle = Clock::now();
    for (int i = 0; i < kBurst; ++i) two.step(a);
    const auto end = Clock::now();
    std::thread other([&] { free_run(half1, a, kBurst); });
    free_run(half0, a, kBurst);
    other.join();
    ideal += Clock::now() - end;
    t1 += middle - start;
    t2 += end - middle;
  }
  state.counters["speedup"] = double(t1.count()) / double(t2.count());
  state.counters["ideal_speedup"] = double(t1.count()) / double(ideal.count());
  state.counters["steps/s 1 thread"] =
      double(state.iterations()) * kBurst * kCopies / std::chrono::duration<double>(t1).count();
  state.counters["steps/s 2 threads"] =
      double(state.iterations()) * kBurst * kCopies / std::chrono::duration<double>(t2).count();
}

}  // namespace

BENCHMARK(BM_single_step)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_vector_env)->Arg(1)->Arg(2)->Unit(benchmark::kMicrosecond)->UseRealTime();
BENCHMARK(BM_vector_env_cheap_body)->Arg(1)->Arg(2)->Unit(benchmark::kMicrosecond)->UseRealTime();
BENCHMARK(BM_vector_env_speedup)->Unit(benchmark::kMillisecond)->UseRealTime();

#include "bench_main.hpp"
