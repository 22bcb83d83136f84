// VectorEnv throughput: steps/s of 16 copies of the pure C++ PlanarReacher (8 links) on 1 and 2
// threads, with a frame skip that makes one environment step cost tens of microseconds, like a
// MuJoCo step of a Gymnasium body (a hopper step at frame skip 4 with RK4 is about 65 us here).
//
// The target (issue 4, item 7) is a ratio: 2 threads reach at least 1.8x one thread.
// BM_vector_env_speedup measures that ratio directly: each iteration alternates a burst of steps on
// a 1-thread and a 2-thread VectorEnv, so both see the same machine load, and reports
// `speedup` = time(1 thread) / time(2 threads). BM_vector_env/<threads> give the plain rates.
// BM_single_step gives the cost of one environment step (what the frame skip buys).
#include <benchmark/benchmark.h>

#include <chrono>
#include <random>

#include "odm/env/clip_action.hpp"
#include "odm/env/planar_reacher.hpp"
#include "odm/env/time_limit.hpp"
#include "odm/env/vector_env.hpp"

namespace {

using namespace odm::env;
using odm::Index;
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

void BM_vector_env_speedup(benchmark::State& state) {
  VectorEnv<Body> one(make_body, kCopies, 1), two(make_body, kCopies, 2);
  one.reset(0);
  two.reset(0);
  const RowMatrix<double> a = random_actions(kCopies, one.morphology().flat_action_size());
  using Clock = std::chrono::steady_clock;
  Clock::duration t1{}, t2{};
  constexpr int kBurst = 20;
  for (auto _ : state) {
    const auto start = Clock::now();
    for (int i = 0; i < kBurst; ++i) one.step(a);
    const auto middle = Clock::now();
    for (int i = 0; i < kBurst; ++i) two.step(a);
    const auto end = Clock::now();
    t1 += middle - start;
    t2 += end - middle;
  }
  state.counters["speedup"] = double(t1.count()) / double(t2.count());
  state.counters["steps/s 1 thread"] =
      double(state.iterations()) * kBurst * kCopies / std::chrono::duration<double>(t1).count();
  state.counters["steps/s 2 threads"] =
      double(state.iterations()) * kBurst * kCopies / std::chrono::duration<double>(t2).count();
}

}  // namespace

BENCHMARK(BM_single_step)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_vector_env)->Arg(1)->Arg(2)->Unit(benchmark::kMicrosecond)->UseRealTime();
BENCHMARK(BM_vector_env_speedup)->Unit(benchmark::kMillisecond)->UseRealTime();

#include "bench_main.hpp"
