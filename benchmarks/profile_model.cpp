// Where an ODM pretraining step's time goes: the step of bench_model's model_train (paper
// preset, batch 64, T_w 10), with the graph's per-statement timers on (ad::Graph::enable_profile).
// With `act`, where an acting call's time goes instead (bench_model's model_act: the
// ActingNetwork's two graphs, every copy's window moved by one step a call).
//
//   ODM_NUM_THREADS=1 build/release/benchmarks/profile_model [hopper|unimal] [steps] [GFLOP a step]
//   ODM_NUM_THREADS=1 build/release/benchmarks/profile_model act [hopper|unimal] [copies] [calls]
//
// Prints forward, backward and AdamW totals, the time by kind of statement (its expression type,
// nested templates shortened) and the slowest statements with their shapes, in the thread's CPU
// time (a shared machine's wall time measures the other jobs too), with the product GFLOP/s that
// CPU time gives. Run it with ODM_NUM_THREADS=1: with more the pool's share is not counted.
#include <cxxabi.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <map>
#include <memory>
#include <random>
#include <string>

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

std::string demangle(const std::string& mangled) {
  int status = 0;
  std::unique_ptr<char, void (*)(void*)> d(
      abi::__cxa_demangle(mangled.c_str(), nullptr, nullptr, &status), std::free);
  return status == 0 ? std::string(d.get()) : mangled;
}

// Drops namespaces and template arguments nested deeper than `depth`.
std::string shorten(const std::string& type, int depth) {
  std::string out;
  int level = 0;
  for (std::size_t i = 0; i < type.size(); ++i) {
    const char c = type[i];
    if (c == '<') {
      if (level < depth) out += c;
      else if (level == depth) out += "<..>";
      ++level;
    } else if (c == '>') {
      --level;
      if (level < depth) out += c;
    } else if (level <= depth) {
      out += c;
    }
  }
  for (const std::string ns : {"odm::ad::ops::", "odm::ad::", "(anonymous namespace)::"})
    for (std::size_t p; (p = out.find(ns)) != std::string::npos;) out.erase(p, ns.size());
  return out;
}

}  // namespace

double thread_cpu() {
  timespec ts{};
  ::clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return double(ts.tv_sec) + 1e-9 * double(ts.tv_nsec);
}

// The statements' time by kind, then the slowest statements, per step of `steps`.
void print_profile(const std::vector<ad::Graph<S>::StatementProfile>& profile, double steps, double total) {
  std::map<std::string, std::pair<double, double>> by_kind;
  std::map<std::string, int> count;
  for (const auto& p : profile) {
    auto& k = by_kind[shorten(demangle(p.kind), 2)];
    k.first += p.forward_seconds, k.second += p.backward_seconds;
    ++count[shorten(demangle(p.kind), 2)];
  }
  std::vector<std::pair<std::string, std::pair<double, double>>> kinds(by_kind.begin(), by_kind.end());
  std::sort(kinds.begin(), kinds.end(), [](const auto& a, const auto& b) {
    return a.second.first + a.second.second > b.second.first + b.second.second;
  });
  std::printf("\n%-9s %-9s %-6s %s\n", "fwd ms", "bwd ms", "count", "statement kind");
  for (const auto& [k, t] : kinds)
    if (t.first + t.second > 0.002 * total)
      std::printf("%-9.3f %-9.3f %-6d %s\n", 1e3 * t.first / steps, 1e3 * t.second / steps, count[k], k.c_str());
  auto stmts = profile;
  std::sort(stmts.begin(), stmts.end(), [](const auto& a, const auto& b) {
    return a.forward_seconds + a.backward_seconds > b.forward_seconds + b.backward_seconds;
  });
  std::printf("\nslowest statements\n%-9s %-9s %-12s %s\n", "fwd ms", "bwd ms", "shape", "kind");
  for (std::size_t i = 0; i < std::min<std::size_t>(20, stmts.size()); ++i) {
    const auto& p = stmts[i];
    char shape[32];
    std::snprintf(shape, sizeof shape, "%ldx%ld", long(p.rows), long(p.cols));
    std::printf("%-9.3f %-9.3f %-12s %s\n", 1e3 * p.forward_seconds / steps, 1e3 * p.backward_seconds / steps,
                shape, shorten(demangle(p.kind), 3).c_str());
  }
}

env::Morphology body_named(const std::string& which) {
  return which == "hopper" ? test::hopper_like() : test::unimal_like("unimal", 12);
}

int profile_act(const std::string& which, Index copies, int calls) {
  const env::Morphology body = body_named(which);
  model::OdmModel<S> m(model::paper_preset(), {model::family_of(body, which)});
  std::mt19937_64 rng(1);
  m.reset(rng);
  model::ActingNetwork<S> net(m, which, body, copies);
  bench::RollingWindows<S> w(body, copies, m.window());
  for (int i = 0; i < 3; ++i) w.advance(), net.forward(w.data.view());
  net.encode_graph().enable_profile();
  net.heads_graph().enable_profile();
  const double t0 = thread_cpu();
  for (int i = 0; i < calls; ++i) w.advance(), net.forward(w.data.view());
  const double total = thread_cpu() - t0;
  double enc = 0, heads = 0;
  for (const auto& p : net.encode_graph().profile()) enc += p.forward_seconds;
  for (const auto& p : net.heads_graph().profile()) heads += p.forward_seconds;
  std::printf("act %s, %ld copies, %d calls: CPU %.3f ms a call = encode graph %.3f + heads graph "
              "%.3f (+ %.3f outside statements: window checks and copies)\n",
              which.c_str(), long(copies), calls, 1e3 * total / calls, 1e3 * enc / calls,
              1e3 * heads / calls, 1e3 * (total - enc - heads) / calls);
  std::printf("\n-- encode graph (Enc_M, embeddings, step MLPs) --");
  print_profile(net.encode_graph().profile(), calls, total);
  std::printf("\n-- heads graph (time model, refinement, heads) --");
  print_profile(net.heads_graph().profile(), calls, total);
  return 0;
}

int main(int argc, char** argv) {
  if (argc > 1 && std::string(argv[1]) == "act") {
    const std::string body = argc > 2 ? argv[2] : "unimal";
    if (body != "hopper" && body != "unimal") {
      std::fprintf(stderr, "profile_model: body must be hopper or unimal (got '%s')\n", body.c_str());
      return 2;
    }
    const long copies = argc > 3 ? std::atol(argv[3]) : 1;
    const int calls = argc > 4 ? std::atoi(argv[4]) : 200;
    if (copies < 1 || calls < 1) {
      std::fprintf(stderr, "profile_model: copies and calls must be positive\n");
      return 2;
    }
    return profile_act(body, copies, calls);
  }
  const std::string which = argc > 1 ? argv[1] : "unimal";
  const int steps = argc > 2 ? std::atoi(argv[2]) : 5;
  const double flops = argc > 3 ? std::atof(argv[3]) * 1e9 : 0;  // GFLOP a step, if known
  if (which != "hopper" && which != "unimal") {
    std::fprintf(stderr, "profile_model: body must be hopper or unimal (got '%s')\n", which.c_str());
    return 2;
  }
  const env::Morphology body = body_named(which);
  const Index B = 64, T = 10;
  model::OdmModel<S> m(model::paper_preset(), {model::family_of(body, which)});
  std::mt19937_64 rng(1);
  m.reset(rng);
  ad::Graph<S> g;
  auto net = m.build(g, which, body, B, T);
  const test::BatchData<S> data(body, B, T, 2);
  m.set_inputs(net, data.view());
  auto action_target = g.input(net.action_mean.rows(), net.action_mean.cols());
  auto state_target = g.input(net.state_prediction.rows(), net.state_prediction.cols());
  action_target.assign(bench::random(action_target.rows(), action_target.cols(), 3));
  state_target.assign(bench::random(state_target.rows(), state_target.cols(), 4));
  auto loss = g.let(ad::mse(net.action_mean, action_target) +
                    ad::mse(net.state_prediction, state_target) * S(0.1));
  optim::AdamW<S> adam(nn::parameters<S>(m), {.lr = 1e-4, .weight_decay = 0.01});
  for (int i = 0; i < 2; ++i) g.forward(), g.backward(loss), adam.step();
  g.enable_profile();
  auto cpu = thread_cpu;
  double adam_s = 0;
  const auto w0 = std::chrono::steady_clock::now();
  const double t0 = cpu();
  for (int i = 0; i < steps; ++i) {
    g.forward();
    g.backward(loss);
    const double a0 = cpu();
    adam.step();
    adam_s += cpu() - a0;
  }
  const double total = cpu() - t0;
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - w0).count();
  double fwd = 0, bwd = 0;
  for (const auto& p : g.profile()) fwd += p.forward_seconds, bwd += p.backward_seconds;
  const double n = steps;
  std::printf("%s, batch %ld, T_w %ld, %d steps: CPU %.1f ms a step = forward %.1f + backward %.1f + "
              "AdamW %.1f (+ %.1f outside statements); wall %.1f ms a step\n",
              which.c_str(), long(B), long(T), steps, 1e3 * total / n, 1e3 * fwd / n,
              1e3 * bwd / n, 1e3 * adam_s / n, 1e3 * (total - fwd - bwd - adam_s) / n,
              1e3 * wall / n);
  if (flops > 0)
    std::printf("products: %.1f GFLOP a step (given), %.0f GFLOP/s of CPU time\n", flops / 1e9,
                flops / (total / n) / 1e9);
  print_profile(g.profile(), n, total);
  return 0;
}
