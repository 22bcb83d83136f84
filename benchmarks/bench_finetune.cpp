// ODM finetuning's model work, timed for benchmarks/compare_finetune.py (which runs the PyTorch
// re-implementation at the same shapes in the same run and prints the ratio).
//   bench_finetune act <body> <copies> <rounds>          one acting call for the copies, as the
//       rollout makes it (rl::GaussianActor: the policy's ActingNetwork, then sampling), each
//       copy's window moved by one step since the last call (the steady state)
//   bench_finetune act_reencode <body> <copies> <rounds> the same, the network made to forget its
//       cached step tokens before each call, so it encodes every step of the windows (the
//       encoder work of a forward over whole windows, which the PyTorch peer does)
//   bench_finetune update <body> <minibatch> <rounds>    one update step on a minibatch of
//       windows (rl::PpoMinibatch, as rl::Ppo runs it): the windows handed to the policy, the
//       forward of policy, value and L_ft = eta_1 L_PPO + eta_2 L_pretrain, backward,
//       gradient-norm clip, AdamW
// Shapes and settings: `odm finetune`'s defaults (preset tuned, model `small` from scratch: e 64,
// 2 heads, 2 encoder layers and 2 time layers of FF 256, T_w 10, prompt and both refinements,
// interleaved) at --envs 32: PPO's loss clip 0.2, no value clip, eta_C 0.5, no entropy or KL
// term; eta_1 1, eta_2 1e-5, eta_i 1, eta_p 0.1; grad norm 0.5; AdamW lr 3e-4, eps 1e-5,
// weight decay 0.01. Bodies: hopper (K 3, n 2, m 1, x 5: 11 observations, 3 actions) and the
// Unimal layout of `odm finetune --unimal` from scratch (12 limbs x 52 features, 2 slots, no
// exteroception), copy / window b on a body of 3 + b mod 10 limbs (ten bodies in the layout).
// float32; threads: ODM_NUM_THREADS. Prints one JSON line: the median seconds per call.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <random>
#include <string>
#include <vector>

#include "odm/env/padded_layout.hpp"
#include "odm/kernels/threads.hpp"
#include "odm/optim/adam.hpp"
#include "odm/optim/clip.hpp"
#include "odm/rl/gaussian_actor.hpp"
#include "odm/rl/odm_actor_critic.hpp"
#include "odm/rl/ppo_config.hpp"
#include "odm/rl/ppo_minibatch.hpp"
#include "support/model_bodies.hpp"
#include "trainer/pretrain_settings.hpp"

using namespace odm;

namespace {

using Policy = rl::OdmActorCritic<float>;
constexpr Index kUnimalBodies = 10;


// `odm finetune`'s tuned preset: SB3's PPO with weight decay 0.01 and the paper's eta_2.
rl::PpoConfig tuned_ppo() {
  rl::PpoConfig c = rl::PpoConfig::sb3();
  c.weight_decay = 0.01;
  c.loss.ppo_weight = 1.0;
  c.loss.auxiliary_weight = 1e-5;
  return c;
}

// The body, and what the vector environment reports: the body itself, or the padded layout
// with the bodies' own morphologies in it.
struct Bodies {
  env::Morphology environment;
  std::vector<env::Morphology> bodies;  // Unimal: limbs 3..12
  bool padded = false;
};
Bodies bodies_of(const std::string& name) {
  if (name == "hopper") return {test::hopper_like(), {}, false};
  if (name != "unimal") {
    std::fprintf(stderr, "unknown body '%s' (hopper, unimal)\n", name.c_str());
    std::exit(2);
  }
  const env::PaddedLayout layout{12, 52, 2, 0};
  Bodies b{layout.morphology("unimal-layout"), {}, true};
  for (Index k = 0; k < kUnimalBodies; ++k) b.bodies.push_back(test::unimal_like("unimal" + std::to_string(k), 3 + k));
  return b;
}

// One random step of sample b in the environment's flat order: its body's cells (and, padded,
// the body's token and action flags), and a previous action.
void random_step(const Bodies& b, Index sample, std::mt19937_64& rng, Eigen::Ref<RowMatrix<float>> obs,
                 Eigen::Ref<RowMatrix<float>> previous_action) {
  std::normal_distribution<float> n;
  obs.setZero();
  previous_action.setZero();
  if (!b.padded) {
    for (Index i = 0; i < obs.cols(); ++i) obs(0, i) = n(rng);
    for (Index i = 0; i < previous_action.cols(); ++i) previous_action(0, i) = n(rng);
    return;
  }
  const env::PaddedLayout l = env::PaddedLayout::of(b.environment);
  const env::Morphology& body = b.bodies[std::size_t(sample % kUnimalBodies)];
  for (Index k = 0; k < body.joints; ++k) {
    for (Index f = 0; f < l.features; ++f)
      if (body.obs_mask(k, f)) obs(0, k * l.features + f) = n(rng);
    if (body.obs_mask.row(k).any() || body.act_mask.row(k).any()) obs(0, l.token_flags_begin() + k) = 1;
  }
  for (const auto& [j, s] : body.flat_action) {
    obs(0, l.action_flags_begin() + j * l.slots + s) = 1;
    previous_action(0, j * l.slots + s) = n(rng);
  }
}

// B windows of T steps, every step real (episodes older than the window).
void fill_windows(const Bodies& b, rl::ObservationWindow<float>& w, std::mt19937_64& rng) {
  const Index T = w.context();
  for (Index s = 0; s < w.batch(); ++s)
    for (Index h = 0; h < T; ++h) random_step(b, s, rng, w.flat.row(s * T + h), w.previous_actions.row(s * T + h));
  w.valid.setConstant(true);
  for (Index s = 0; s < w.batch(); ++s)
    for (Index h = 0; h < T; ++h) w.timesteps(s, h) = 100 + h;
}

// Each copy's window moves by one step: the oldest leaves, a new random step arrives.
void advance(const Bodies& b, rl::ObservationWindow<float>& w, std::mt19937_64& rng) {
  const Index T = w.context();
  for (Index s = 0; s < w.batch(); ++s) {
    for (Index h = 0; h + 1 < T; ++h) {
      w.flat.row(s * T + h) = w.flat.row(s * T + h + 1);
      w.previous_actions.row(s * T + h) = w.previous_actions.row(s * T + h + 1);
    }
    random_step(b, s, rng, w.flat.row(s * T + T - 1), w.previous_actions.row(s * T + T - 1));
    for (Index h = 0; h < T; ++h) w.timesteps(s, h) += 1;
  }
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 5) {
    std::fprintf(stderr, "usage: %s act|act_reencode|update hopper|unimal <rows> <rounds>\n", argv[0]);
    return 2;
  }
  const std::string what = argv[1], body_name = argv[2];
  const Index rows = std::atol(argv[3]);
  const int rounds = std::atoi(argv[4]);
  if (rows < 1 || rounds < 1) {
    std::fprintf(stderr, "rows and rounds must be >= 1\n");
    return 2;
  }
  kernels::num_threads();  // reads ODM_NUM_THREADS and sizes the pool
  const Bodies b = bodies_of(body_name);
  const model::BodyFamily family =
      b.padded ? model::family_of(env::PaddedLayout::of(b.environment), "unimal") : model::family_of(b.environment, "hopper");
  model::OdmModel<float> model(examples::pretrain_model_preset("small"), {family});  // odm finetune --model small
  std::mt19937_64 rng(0);
  model.reset(rng);
  nn::init::constant(model.body(family.name).log_std, -1.0);  // the tuned preset's log_std_init
  Policy policy = b.padded ? Policy(model, family.name, b.environment, b.bodies) : Policy(model, family.name, b.environment);
  const rl::PpoConfig config = tuned_ppo();
  policy.with_pretraining_loss({1.0, 0.1});
  const Index T = policy.context_length();
  std::vector<double> times;
  using Clock = std::chrono::steady_clock;
  if (what == "act" || what == "act_reencode") {
    rl::GaussianActor<Policy> actor(policy, rows);
    rl::ObservationWindow<float> w(b.environment, rows, T);
    fill_windows(b, w, rng);
    RowMatrix<float> actions(rows, b.environment.flat_action_size());
    std::vector<double> log_probs(static_cast<std::size_t>(rows));
    for (int r = 0; r < rounds + 2; ++r) {  // two calls to warm up: the first encodes every step
      advance(b, w, rng);
      const auto t0 = Clock::now();
      if (what == "act_reencode") actor.parameters_changed();
      actor.forward(w.view());
      actor.sample(rng, false, actions, log_probs);
      if (r > 1) times.push_back(std::chrono::duration<double>(Clock::now() - t0).count());
    }
  } else if (what == "update") {
    rl::PpoMinibatch<Policy> L(policy, b.environment, rows, config.loss);
    fill_windows(b, L.windows, rng);
    std::normal_distribution<float> n;
    for (Index i = 0; i < L.executed.size(); ++i) L.executed.data()[i] = n(rng);
    auto fill = [&](ad::Var<float>& v) {
      for (Index i = 0; i < v.value().size(); ++i) v.value().data()[i] = n(rng);
    };
    fill(L.loss.advantages), fill(L.loss.returns), fill(L.loss.old_values);
    // Actions drawn from the policy itself and their log-probabilities as the old ones: ratios
    // near 1, as in a real first epoch.
    policy.set_observations(L.net, L.windows.view());
    policy.set_auxiliary_targets(L.net, L.windows.view(), L.executed);
    L.graph.forward();
    {
      const auto mean = L.net.heads.mean.value();
      const auto ls = L.net.heads.log_std.value();
      auto a = L.loss.actions.value();
      for (Index r = 0; r < a.rows(); ++r)
        for (Index j = 0; j < a.cols(); ++j) a(r, j) = mean(r, j) + std::exp(ls(ls.rows() == 1 ? 0 : r, j)) * n(rng);
    }
    L.loss.old_means.value() = L.net.heads.mean.value();
    L.loss.old_log_stds.value() = L.net.heads.log_std.value().rows() == 1
                                      ? RowMatrix<float>(L.net.heads.log_std.value().replicate(rows, 1))
                                      : RowMatrix<float>(L.net.heads.log_std.value());
    L.graph.forward();
    L.loss.old_log_probs.value() = L.loss.log_probs.value();
    auto params = policy.parameters();
    optim::AdamW<float> adamw(params, {.lr = config.lr, .eps = config.adam_eps, .weight_decay = config.weight_decay});
    for (int r = 0; r < rounds + 1; ++r) {
      const auto t0 = Clock::now();
      policy.set_observations(L.net, L.windows.view());
      policy.set_auxiliary_targets(L.net, L.windows.view(), L.executed);
      L.graph.forward();
      L.graph.backward(L.objective);
      optim::clip_grad_norm(params, config.max_grad_norm);
      adamw.step();
      if (r > 0) times.push_back(std::chrono::duration<double>(Clock::now() - t0).count());
    }
    if (!std::isfinite(double(L.objective.value()(0, 0)))) {
      std::fprintf(stderr, "bench_finetune: the loss is not finite\n");
      return 1;
    }
  } else {
    std::fprintf(stderr, "unknown case '%s' (act, act_reencode, update)\n", what.c_str());
    return 2;
  }
  std::printf("{\"case\": \"%s\", \"body\": \"%s\", \"rows\": %ld, \"threads\": %d, \"seconds\": %.6g}\n", what.c_str(),
              body_name.c_str(), long(rows), kernels::num_threads(), median(times));
  return 0;
}
