// The ODM model (include/odm/model/) at the paper preset (e 128, 2 heads, T_w 10):
//   model_train/<body>          one pretraining step at batch 64: forward, backward, AdamW.
//                               Loss: MSE of every step's action mean and (x 0.1) next-state
//                               prediction against fixed targets (zero in masked cells).
//   model_act/<body>/<copies>   acting for N copies, as PPO and evaluation act: each call every
//                               copy's window moves one step (a new random step), and the
//                               forward-only ActingNetwork (model/acting_network.hpp) encodes
//                               the new step only and runs the time model and heads.
//   model_act_reencode/...      the same network made to forget its tokens each call, so it
//                               re-encodes all T_w steps: forward-only, no token cache.
//   model_act_graph/...         the training graph's forward (build(), last step's heads) on
//                               fixed windows: what acting did before the ActingNetwork.
// Bodies: 0 hopper (K 3, n 2, m 1, x 5), 1 Unimal (K 12, n 52, m 2, x 0; the padded layout,
// all 12 limbs present). benchmarks/compare_model.py runs this binary and the PyTorch
// re-implementation (tests/torch/check_model_golden.py) in one go and reports the ratios.
// Graphs are built once; the timed loop allocates nothing (model_bodies_test checks that).
#include <benchmark/benchmark.h>

#include <algorithm>
#include <random>
#include <utility>

#include "bench_support.hpp"
#include "rolling_windows.hpp"
#include "odm/ad/ops/elementwise.hpp"
#include "odm/ad/ops/mse.hpp"
#include "odm/model/acting_network.hpp"
#include "odm/model/odm_model.hpp"
#include "odm/optim/adam.hpp"
#include "support/model_bodies.hpp"
#include "support/model_fixture.hpp"

namespace {

using namespace odm;
using S = float;
constexpr Index kWindow = 10, kTrainBatch = 64;

env::Morphology body_of(Index which) {
  return which == 0 ? test::hopper_like() : test::unimal_like("unimal", 12);
}
const char* family_name(Index which) { return which == 0 ? "hopper" : "unimal"; }

void BM_model_train(benchmark::State& state) {
  const env::Morphology body = body_of(state.range(0));
  model::OdmModel<S> m(model::paper_preset(), {model::family_of(body, family_name(state.range(0)))});
  std::mt19937_64 rng(1);
  m.reset(rng);
  ad::Graph<S> g;
  auto net = m.build(g, family_name(state.range(0)), body, kTrainBatch, kWindow);
  const test::BatchData<S> data(body, kTrainBatch, kWindow, 2);
  m.set_inputs(net, data.view());
  auto action_target = g.input(net.action_mean.rows(), net.action_mean.cols());
  auto state_target = g.input(net.state_prediction.rows(), net.state_prediction.cols());
  action_target.assign(bench::random(action_target.rows(), action_target.cols(), 3));
  state_target.assign(bench::random(state_target.rows(), state_target.cols(), 4));
  auto loss = g.let(ad::mse(net.action_mean, action_target) +
                    ad::mse(net.state_prediction, state_target) * S(0.1));
  optim::AdamW<S> adam(nn::parameters<S>(m), {.lr = 1e-4, .weight_decay = 0.01});
  auto step = [&] {
    g.forward();
    g.backward(loss);
    adam.step();
  };
  for (int i = 0; i < 2; ++i) step();
  for (auto _ : state) {
    step();
    benchmark::ClobberMemory();
  }
}

void BM_model_act_graph(benchmark::State& state) {
  const env::Morphology body = body_of(state.range(0));
  const Index copies = state.range(1);
  model::OdmModel<S> m(model::paper_preset(), {model::family_of(body, family_name(state.range(0)))});
  std::mt19937_64 rng(1);
  m.reset(rng);
  ad::Graph<S> g;
  auto net = m.build(g, family_name(state.range(0)), body, copies, kWindow, model::HeadRows::last_step);
  const test::BatchData<S> data(body, copies, kWindow, 5);
  for (int i = 0; i < 2; ++i) m.set_inputs(net, data.view()), g.forward();
  for (auto _ : state) {
    m.set_inputs(net, data.view());
    g.forward();
    benchmark::DoNotOptimize(net.action_mean.value().data());
    benchmark::ClobberMemory();
  }
  state.counters["graph_MiB"] = double(g.bytes_reserved()) / (1 << 20);
}

void act(benchmark::State& state, bool reencode) {
  const env::Morphology body = body_of(state.range(0));
  const Index copies = state.range(1);
  model::OdmModel<S> m(model::paper_preset(), {model::family_of(body, family_name(state.range(0)))});
  std::mt19937_64 rng(1);
  m.reset(rng);
  model::ActingNetwork<S> net(m, family_name(state.range(0)), body, copies);
  bench::RollingWindows<S> w(body, copies, kWindow);
  for (int i = 0; i < 2; ++i) w.advance(), net.forward(w.data.view());
  Index encoded = 0, calls = 0;
  for (auto _ : state) {
    w.advance();
    if (reencode) net.forget_tokens();
    net.forward(w.data.view());
    encoded += net.encoded_steps(), ++calls;
    benchmark::DoNotOptimize(net.action_mean().value().data());
    benchmark::ClobberMemory();
  }
  state.counters["encoded_steps"] = double(encoded) / double(std::max<Index>(calls, 1));
  state.counters["graph_MiB"] = double(net.bytes_reserved()) / (1 << 20);
}
void BM_model_act(benchmark::State& state) { act(state, false); }
void BM_model_act_reencode(benchmark::State& state) { act(state, true); }

BENCHMARK(BM_model_train)->ArgName("body")->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond)->UseRealTime();
const bool acting_registered = [] {
  for (auto [name, fn] : {std::pair{"BM_model_act", &BM_model_act},
                          std::pair{"BM_model_act_reencode", &BM_model_act_reencode},
                          std::pair{"BM_model_act_graph", &BM_model_act_graph}})
    benchmark::RegisterBenchmark(name, fn)
        ->ArgNames({"body", "copies"})
        ->Args({0, 1})->Args({0, 32})->Args({1, 1})->Args({1, 32})
        ->Unit(benchmark::kMillisecond)
        ->UseRealTime();
  return true;
}();

}  // namespace

#include "bench_main.hpp"
