// Forward + backward of one pre-LayerNorm transformer block at ODM's shapes: width 128, 2 heads,
// feed-forward 512 (4 x width), causal self-attention over 20 tokens, at batch 64 (1280 token
// rows) and batch 1 (20 rows). benchmarks/compare_transformer.py runs this binary and the same
// block in PyTorch (tests/torch/odm_reference.py) in one go and reports the ratios.
//
// The graph is built once; each iteration is graph.forward() + graph.backward(seed), which is
// what a training step costs before the optimizer. Names are "transformer_block/<batch>".
#include <benchmark/benchmark.h>

#include "bench_support.hpp"

#include <random>

#include "odm/nn/transformer.hpp"

namespace {

using namespace odm::ad;
using odm::bench::Mat;
constexpr Index kWidth = 128, kTokens = 20, kFfn = 512;

using odm::bench::random;

// FLOPs of one forward + backward (backward = 2x forward for every product).
double block_flops(Index batch) {
  const double rows = double(batch * kTokens);
  const double linear = 2 * rows * kWidth * (4.0 * kWidth + 2.0 * kFfn);
  const double attention = 2 * 2.0 * batch * kTokens * kTokens * kWidth;
  return 3 * (linear + attention);
}

void BM_transformer_block(benchmark::State& state) {
  const Index batch = state.range(0);
  std::mt19937_64 rng(1);
  odm::nn::TransformerBlock<float, 2, kWidth> block(kWidth, odm::nn::BlockOptions{kFfn});
  block.reset(rng);
  Graph<float> g;
  auto x = g.input<Dynamic, kWidth>(batch * kTokens, kWidth, GradMode::accumulate);
  x.assign(random(batch * kTokens, kWidth, 2));
  const auto y = block(g, x, odm::nn::AttentionContext{batch, true});
  const Mat seed = random(y.rows(), y.cols(), 3);
  for (int i = 0; i < 3; ++i) g.forward(), g.backward(y, seed);
  for (auto _ : state) {
    g.forward();
    g.backward(y, seed);
    benchmark::ClobberMemory();
  }
  state.counters["GFLOP/s"] = benchmark::Counter(block_flops(batch),
                                                 benchmark::Counter::kIsIterationInvariantRate,
                                                 benchmark::Counter::kIs1000);
}

BENCHMARK(BM_transformer_block)->Arg(64)->Arg(1)->Unit(benchmark::kMicrosecond)->UseRealTime();

}  // namespace

#include "bench_main.hpp"
