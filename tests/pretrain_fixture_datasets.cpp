// Writes small pioneer datasets for `odm pretrain`'s end-to-end tests (tests/trainer/pretrain_*.sh)
// and for trying it before real pioneers exist: planar reachers with 2 and 3 links, each rolled
// out by a fixed linear-tanh policy ("expert": deterministic, so imitation has a known answer),
// by uniform random actions ("random") and by a controller that does reach ("reaching": Jacobian
// transpose on the fingertip's error, with damping and a little noise: a demonstration worth
// imitating, for odm finetune's learning test), in D4RL files with odm's body metadata.
// With --shapes it writes instead the benchmark bodies' shapes (tests/support/model_bodies.hpp:
// hopper K 3 n 2 m 1 x 5, Unimal 12 limbs x 52 features, 2 slots) with the known-answer data of
// tests/support/pretrain_fixtures.hpp, for timing `odm pretrain` (benchmarks/compare_pretrain.py).
// Usage: pretrain_fixture_datasets <folder> [episodes] [--shapes]
#include <algorithm>
#include <cmath>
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

enum class Pioneer { expert, random, reaching };

// The reaching controller: u_j = clip(gain J_j . (target - tip) - damping qvel_j) + noise, from
// the flat observation (cos q, sin q, target xy, qvel, tip - target xyz), q relative angles.
void reach(const Eigen::VectorXd& s, Index K, double link, std::mt19937_64& rng, std::vector<double>& a) {
  std::normal_distribution<double> noise(0.0, 0.05);
  const double ex = -s[3 * K + 2], ey = -s[3 * K + 3];  // target - tip
  double phi = 0;
  std::vector<double> phis(static_cast<std::size_t>(K));
  for (Index k = 0; k < K; ++k) phis[std::size_t(k)] = phi += std::atan2(s[K + k], s[k]);
  for (Index j = 0; j < K; ++j) {
    double jx = 0, jy = 0;
    for (Index k = j; k < K; ++k) jx -= link * std::sin(phis[std::size_t(k)]), jy += link * std::cos(phis[std::size_t(k)]);
    const double u = 30.0 * (jx * ex + jy * ey) - 0.05 * s[2 * K + 2 + j] + noise(rng);
    a[std::size_t(j)] = std::clamp(u, -1.0, 1.0);
  }
}

data::Dataset roll_out(Index links, Pioneer who, Index episodes, std::uint64_t seed) {
  const bool expert = who == Pioneer::expert;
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
  d.pioneer = std::string(expert ? "linear-tanh policy (fixed weights)"
                          : who == Pioneer::random ? "uniform random actions"
                                                   : "Jacobian-transpose reaching controller") +
              ", seed " + std::to_string(seed);
  std::vector<std::vector<double>> obs, act;
  std::vector<double> rew;
  std::vector<std::uint8_t> term, tout;
  std::vector<double> a(static_cast<std::size_t>(na));
  for (Index ep = 0; ep < episodes; ++ep) {
    Eigen::VectorXd s = e.reset(seed * 1000 + std::uint64_t(ep)).flat;
    for (;;) {
      if (who == Pioneer::reaching)
        reach(s, na, e.inner().link_length(), rng, a);
      else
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
    for (Pioneer who : {Pioneer::expert, Pioneer::random, Pioneer::reaching}) {
      const char* level = who == Pioneer::expert ? "expert" : who == Pioneer::random ? "random" : "reaching";
      const std::string path = dir + "/reacher" + std::to_string(links) + "-" + level + ".hdf5";
      data::write_d4rl(path, roll_out(links, who, episodes, std::uint64_t(links * 10 + 1 + int(who))));
      std::printf("wrote %s\n", path.c_str());
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "pretrain_fixture_datasets: %s\n", e.what());
    return 1;
  }
  return 0;
}
