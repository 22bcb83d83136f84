// A Decision Transformer train step at the DT paper's gym shapes (issue 17, item 6): batch 64
// windows of 20 steps (60 tokens each, 3840 token rows), width 128, 3 layers, 1 head, dropout 0.1,
// hopper's sizes (n_s 11, n_a 3: tests/support/model_bodies.hpp's hopper_like). One step = draw the batch from a dataset, dropout masks, forward,
// backward, gradient clipping, AdamW: offline::DtTrainer::step(). benchmarks/compare_dt.py runs
// the same step in PyTorch (tests/torch/dt_reference.py) in the same run.
#include <random>

#include "bench_main.hpp"
#include "odm/offline/dt_trainer.hpp"
#include "support/model_bodies.hpp"

namespace {

using namespace odm;

data::Dataset random_episodes(const env::Morphology& body, Index episodes, Index length) {
  data::Dataset d;
  d.body = body;
  d.resize(episodes * length);
  std::mt19937_64 rng(1);
  std::normal_distribution<float> n;
  for (Index i = 0; i < d.observations.size(); ++i) d.observations.data()[i] = n(rng);
  for (Index i = 0; i < d.next_observations.size(); ++i) d.next_observations.data()[i] = n(rng);
  for (Index i = 0; i < d.actions.size(); ++i) d.actions.data()[i] = std::tanh(n(rng));
  for (Index i = 0; i < d.rewards.size(); ++i) d.rewards[i] = 1 + 0.1f * n(rng);
  for (Index e = 0; e < episodes; ++e) d.timeouts[std::size_t((e + 1) * length - 1)] = 1;
  d.finish("bench_dt");
  return d;
}

void BM_DtTrainStep(benchmark::State& state) {
  static const data::Dataset data = random_episodes(test::hopper_like(), 100, 1000);
  model::DtConfig c;
  c.state_dim = 11, c.act_dim = 3;
  model::DecisionTransformer<float> m(c);
  std::mt19937_64 init(0);
  m.reset(init);
  offline::DtTrainerConfig tc;
  tc.batch = state.range(0);
  offline::DtTrainer<float> trainer(m, data, tc);
  for (int i = 0; i < 3; ++i) trainer.step();  // first-touch of the graph's arena
  for (auto _ : state) benchmark::DoNotOptimize(trainer.step());
  state.SetItemsProcessed(state.iterations() * tc.batch);
}
BENCHMARK(BM_DtTrainStep)->Arg(64)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace
