// MetaMorph's model work, timed for benchmarks/compare_metamorph.py (which runs the PyTorch
// re-implementation at the same shapes in the same run and prints the ratio).
//   bench_metamorph act <copies> <rounds>       one acting forward for the copies (no gradient)
//   bench_metamorph update <minibatch> <rounds> one PPO step on a minibatch: forward of the
//                                               policy and the PPO loss (value clipping on),
//                                               backward, gradient-norm clip 0.5, Adam
// The policy is MetaMorph's (width 128, 5 layers, 2 heads, ffn 1024) on the Unimal layout
// (12 limbs x 52 features, 24 slots, no exteroception), bodies of 3..12 limbs in turn, float32.
// Threads: ODM_NUM_THREADS. Prints one JSON line: the median seconds per call over the rounds.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <random>
#include <string>
#include <vector>

#include "odm/kernels/threads.hpp"
#include "odm/optim/adam.hpp"
#include "odm/optim/clip.hpp"
#include "odm/rl/metamorph_actor_critic.hpp"
#include "odm/rl/observation_window.hpp"
#include "odm/rl/ppo_loss.hpp"

using namespace odm;

namespace {

env::PaddedLayout unimal_layout() { return {12, 52, 2, 0}; }

// B padded observations: sample b has 3 + b mod 10 limbs, the first slot of each driven, the
// second of every other limb.
RowMatrix<float> observations(Index B, std::mt19937_64& rng) {
  const env::PaddedLayout l = unimal_layout();
  RowMatrix<float> flat = RowMatrix<float>::Zero(B, l.flat_obs_size());
  std::normal_distribution<float> n;
  for (Index b = 0; b < B; ++b) {
    const Index limbs = 3 + b % 10;
    for (Index k = 0; k < limbs; ++k) {
      for (Index f = 0; f < l.features; ++f) flat(b, k * l.features + f) = n(rng);
      flat(b, l.token_flags_begin() + k) = 1;
      flat(b, l.action_flags_begin() + 2 * k) = 1;
      if (k % 2 == 0) flat(b, l.action_flags_begin() + 2 * k + 1) = 1;
    }
  }
  return flat;
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 4) {
    std::fprintf(stderr, "usage: %s act|update <rows> <rounds>\n", argv[0]);
    return 2;
  }
  const std::string what = argv[1];
  const Index rows = std::atol(argv[2]);
  const int rounds = std::atoi(argv[3]);
  kernels::num_threads();  // reads ODM_NUM_THREADS and sizes the pool
  const env::PaddedLayout l = unimal_layout();
  rl::MetamorphActorCritic<float> policy(l.morphology("unimal-layout"), rl::MetamorphConfig{});
  std::mt19937_64 rng(0);
  policy.reset(rng);
  const RowMatrix<float> flat = observations(rows, rng);
  const auto batch = rl::ObservationWindow<float>::single_step(policy.morphology(), flat);
  ad::Graph<float> g;
  auto net = policy.build(g, rows);
  std::vector<double> times;
  using Clock = std::chrono::steady_clock;
  if (what == "act") {
    for (int r = 0; r < rounds + 1; ++r) {
      const auto t0 = Clock::now();
      policy.set_observations(net, batch.view());
      g.forward();
      if (r > 0) times.push_back(std::chrono::duration<double>(Clock::now() - t0).count());
    }
  } else if (what == "update") {
    const rl::PpoLossOptions o{.clip = 0.2, .clip_value = 0.2, .critic_coef = 0.25};
    rl::PpoLoss<float> loss = rl::build_ppo_loss(g, net.heads, o);
    std::normal_distribution<float> n;
    auto fill = [&](ad::Var<float>& v) {
      for (Index i = 0; i < v.value().size(); ++i) v.value().data()[i] = n(rng);
    };
    fill(loss.actions), fill(loss.advantages), fill(loss.returns), fill(loss.old_values);
    loss.old_log_probs.value().setConstant(-30.0f);
    auto params = policy.parameters();
    optim::Adam<float> adam(params, {.lr = 3e-4, .eps = 1e-5});
    for (int r = 0; r < rounds + 1; ++r) {
      const auto t0 = Clock::now();
      policy.set_observations(net, batch.view());
      g.forward();
      g.backward(loss.total);
      optim::clip_grad_norm(params, 0.5);
      adam.step();
      if (r > 0) times.push_back(std::chrono::duration<double>(Clock::now() - t0).count());
    }
  } else {
    std::fprintf(stderr, "unknown case '%s' (act, update)\n", what.c_str());
    return 2;
  }
  std::printf("{\"case\": \"%s\", \"rows\": %ld, \"threads\": %d, \"seconds\": %.6g}\n", what.c_str(), long(rows),
              kernels::num_threads(), median(times));
  return 0;
}
