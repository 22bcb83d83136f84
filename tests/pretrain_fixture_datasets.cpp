// Writes small pioneer datasets for `odm pretrain`'s end-to-end tests (tests/trainer/pretrain_*.sh)
// and for trying it before real pioneers exist: planar reachers with 2 and 3 links, each rolled
// out by a fixed linear-tanh policy ("expert": deterministic, so imitation has a known answer)
// and by uniform random actions ("random"), in D4RL files with odm's body metadata.
// With --shapes it writes instead the benchmark bodies' shapes (tests/support/model_bodies.hpp:
// hopper K 3 n 2 m 1 x 5, Unimal 12 limbs x 52 features, 2 slots) with the known-answer data of
// tests/support/pretrain_fixtures.hpp, for timing `odm pretrain` (benchmarks/compare_pretrain.py).
// Usage: pretrain_fixture_datasets <folder> [episodes] [--shapes]
#include <cstdio>
#include <exception>
#include <filesystem>
#include <random>
#include <string>

#include "odm/data/d4rl_file.hpp"
#include "odm/env/planar_reacher.hpp"
#include "odm/env/time_limit.hpp"
#include "support/model_bodies.hpp"
#include "support/pretrain_fixtures.hpp"

namespace {
using namespace odm;

data::Dataset roll_out(Index links, bool expert, Index episodes, std::uint64_t seed) {
  env::PlanarReacherConfig cfg;
  cfg.links = int(links);
  env::TimeLimit<env::PlanarReacher> e(env::PlanarReacher{cfg}, 50);
  const env::Morphology& m = e.morphology();
  const Index ns = m.flat_obs_size(), na = m.flat_action_size();
  std::mt19937_64 fixed(11), rng(seed);
  std::normal_distribution<double> g;
  std::uniform_real_distribution<double> u(-1, 1);
  Eigen::MatrixXd W(na, ns);
  for (Index i = 0; i < W.size(); ++i) W.data()[i] = g(fixed) / std::sqrt(double(ns));
  data::Dataset d;
  d.body = m;
  d.pioneer = std::string(expert ? "linear-tanh policy (fixed weights)" : "uniform random actions") +
              ", seed " + std::to_string(seed);
  std::vector<std::vector<double>> obs, act;
  std::vector<double> rew;
  std::vector<std::uint8_t> term, tout;
  std::vector<double> a(static_cast<std::size_t>(na));
  for (Index ep = 0; ep < episodes; ++ep) {
    Eigen::VectorXd s = e.reset(seed * 1000 + std::uint64_t(ep)).flat;
    for (;;) {
      for (Index j = 0; j < na; ++j) a[std::size_t(j)] = expert ? std::tanh(W.row(j).dot(s)) : u(rng);
      obs.emplace_back(s.data(), s.data() + ns);
      act.push_back(a);
      const env::Step& st = e.step(a);
      rew.push_back(st.reward);
      term.push_back(st.terminated ? 1 : 0);
      tout.push_back(!st.terminated && st.truncated ? 1 : 0);
      s = st.observation.flat;
      if (st.done()) break;
    }
  }
  const Index n = Index(obs.size());
  d.observations.resize(n, ns);
  d.actions.resize(n, na);
  d.rewards.resize(n);
  for (Index i = 0; i < n; ++i) {
    for (Index j = 0; j < ns; ++j) d.observations(i, j) = float(obs[std::size_t(i)][std::size_t(j)]);
    for (Index j = 0; j < na; ++j) d.actions(i, j) = float(act[std::size_t(i)][std::size_t(j)]);
    d.rewards[i] = float(rew[std::size_t(i)]);
  }
  d.terminals = term;
  d.timeouts = tout;
  d.finish();
  return d;
}

}  // namespace

int main(int argc, char** argv) {
  const bool shapes = argc == 4 && std::string(argv[3]) == "--shapes";
  if (argc < 2 || argc > 4 || (argc == 4 && !shapes)) {
    std::fprintf(stderr, "usage: %s <folder> [episodes] [--shapes]\n", argv[0]);
    return 2;
  }
  const std::string dir = argv[1];
  try {
  const Index episodes = argc == 3 ? Index(std::stol(argv[2])) : 40;
  std::filesystem::create_directories(dir);
  if (shapes) {
    for (const env::Morphology& body : {test::hopper_like(), test::unimal_like("unimal", 12)}) {
      const std::string path = dir + "/" + body.name + "-like.hdf5";
      data::write_d4rl(path, test::synthetic_dataset(body, episodes, 100, 0.0, 5, "known-answer linear system"));
      std::printf("wrote %s\n", path.c_str());
    }
    return 0;
  }
  for (Index links : {2, 3})
    for (bool expert : {true, false}) {
      const std::string path = dir + "/reacher" + std::to_string(links) + "-" + (expert ? "expert" : "random") + ".hdf5";
      data::write_d4rl(path, roll_out(links, expert, episodes, std::uint64_t(links * 10 + (expert ? 1 : 2))));
      std::printf("wrote %s\n", path.c_str());
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "pretrain_fixture_datasets: %s\n", e.what());
    return 1;
  }
  return 0;
}
