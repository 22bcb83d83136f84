// Forward + backward of odm's kernels at ODM's shapes (1280 rows = batch 64 x 20 tokens,
// width 128) and at batch 1. benchmarks/compare_torch.py runs this binary and the same work in
// PyTorch in one go and reports the ratios (docs/benchmarks.md).
//
// Every case builds its graph once, then times graph.forward() + graph.backward() only, which
// is how a training loop runs. Names are "<case>/<rows>".
#include <benchmark/benchmark.h>

#include "bench_support.hpp"

#include <random>

#include "odm/ad.hpp"
#include "odm/nn/layer_norm.hpp"
#include "odm/nn/linear.hpp"

namespace {

using namespace odm::ad;
using odm::bench::Mat;
constexpr Index kWidth = 128;

using odm::bench::random;

// Runs forward+backward with an upstream seed until Google Benchmark is satisfied.
void run(benchmark::State& state, Graph<float>& g, const Var<float>& out) {
  const Mat seed = random(out.rows(), out.cols(), 99);
  for (int i = 0; i < 3; ++i) g.forward(), g.backward(out, seed);  // warm up pack buffers, caches
  for (auto _ : state) {
    g.forward();
    g.backward(out, seed);
    benchmark::ClobberMemory();
  }
}

void BM_matmul(benchmark::State& state) {
  const Index rows = state.range(0);
  Graph<float> g;
  auto x = g.input(rows, kWidth, GradMode::accumulate);
  Param<float> w(kWidth, kWidth);
  x.assign(random(rows, kWidth, 1));
  w.assign(random(kWidth, kWidth, 2));
  auto y = g.let(matmul(x, transpose(w)));  // x W^T, as a Linear layer
  run(state, g, y);
  state.counters["GFLOP/s"] = benchmark::Counter(6.0 * rows * kWidth * kWidth,
                                                 benchmark::Counter::kIsIterationInvariantRate,
                                                 benchmark::Counter::kIs1000);
}

void BM_layer_norm(benchmark::State& state) {
  const Index rows = state.range(0);
  Graph<float> g;
  auto x = g.input(rows, kWidth, GradMode::accumulate);
  odm::nn::LayerNorm<float> ln(kWidth);
  x.assign(random(rows, kWidth, 3));
  auto y = g.let(ln(x));
  run(state, g, y);
}

void BM_masked_softmax(benchmark::State& state) {
  const Index rows = state.range(0), cols = state.range(1);
  Graph<float> g;
  auto x = g.input(rows, cols, GradMode::accumulate);
  x.assign(random(rows, cols, 4));
  Mask keep = g.mask(rows, cols);
  for (Index i = 0; i < rows; ++i)  // causal-like: row i keeps its first (i mod cols) + 1 entries
    for (Index j = 0; j < cols; ++j) keep.values()(i, j) = j <= i % cols;
  auto y = g.let(softmax(x, keep));
  run(state, g, y);
}

void BM_mlp(benchmark::State& state) {
  // Linear -> LayerNorm -> ReLU -> Linear, MSE against a target: forward, loss, all gradients.
  const Index rows = state.range(0);
  Graph<float> g;
  std::mt19937_64 rng(5);
  odm::nn::Linear<float> l1(kWidth, kWidth), l2(kWidth, kWidth);
  odm::nn::LayerNorm<float> ln(kWidth);
  l1.reset(rng);
  l2.reset(rng);
  auto x = g.input(rows, kWidth);
  auto t = g.input(rows, kWidth);
  x.assign(random(rows, kWidth, 6));
  t.assign(random(rows, kWidth, 7));
  auto h = g.let(relu(ln(l1(x))));
  auto loss = g.let(mse(l2(h), t));
  for (int i = 0; i < 3; ++i) g.forward(), g.backward(loss);
  for (auto _ : state) {
    g.forward();
    g.backward(loss);
    benchmark::ClobberMemory();
  }
}

BENCHMARK(BM_matmul)->Arg(1280)->Arg(1)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_layer_norm)->Arg(1280)->Arg(1)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_masked_softmax)->Args({1280, 128})->Args({1, 128})->Args({2560, 20})
    ->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_mlp)->Arg(1280)->Arg(1)->Unit(benchmark::kMicrosecond);

}  // namespace

#include "bench_main.hpp"
