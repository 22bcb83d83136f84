// Datasets with a known answer for the pretraining tests: episodes whose observations follow a
// fixed linear system driven by the actions of a fixed policy a = tanh(W s) plus noise (noise 0:
// the "expert", large: the "random" pioneer), so imitation and next-state prediction are both
// learnable, and a tiny model config to learn them in seconds.
#pragma once

#include <cmath>
#include <random>
#include <string>

#include "odm/data/dataset.hpp"
#include "odm/model/config.hpp"

namespace odm::test {

inline data::Dataset synthetic_dataset(const env::Morphology& body, Index episodes, Index length,
                                       double noise, std::uint64_t seed, std::string pioneer) {
  const Index ns = body.flat_obs_size(), na = body.flat_action_size();
  std::mt19937_64 fixed(17);  // the body's dynamics and its policy: the same for every pioneer
  std::normal_distribution<double> g;
  Eigen::MatrixXd W(na, ns), A(ns, ns), Bm(ns, na);
  for (Index i = 0; i < W.size(); ++i) W.data()[i] = g(fixed) / std::sqrt(double(ns));
  for (Index i = 0; i < A.size(); ++i) A.data()[i] = 0.5 * g(fixed) / std::sqrt(double(ns));
  for (Index i = 0; i < Bm.size(); ++i) Bm.data()[i] = g(fixed);
  std::mt19937_64 rng(seed);
  data::Dataset d;
  d.body = body;
  d.pioneer = std::move(pioneer);
  const Index n = episodes * length;
  d.observations.resize(n, ns);
  d.actions.resize(n, na);
  d.rewards.resize(n);
  d.terminals.assign(std::size_t(n), 0);
  d.timeouts.assign(std::size_t(n), 0);
  for (Index e = 0; e < episodes; ++e) {
    Eigen::VectorXd s(ns);
    for (Index j = 0; j < ns; ++j) s[j] = g(rng);
    for (Index t = 0; t < length; ++t) {
      const Index r = e * length + t;
      Eigen::VectorXd a = (W * s).array().tanh();
      for (Index j = 0; j < na; ++j) a[j] = std::clamp(a[j] + noise * g(rng), -1.0, 1.0);
      d.observations.row(r) = s.transpose().cast<float>();
      d.actions.row(r) = a.transpose().cast<float>();
      d.rewards[r] = float(-a.squaredNorm());
      s = (A * s + 0.5 * Bm * a).array().tanh();
    }
    d.timeouts[std::size_t((e + 1) * length - 1)] = 1;
  }
  d.finish();
  return d;
}

inline model::ModelConfig pretrain_test_config(model::Layout layout = model::Layout::interleaved) {
  model::ModelConfig c;
  c.preset = "pretrain-test";
  c.width = 16;
  c.encoder_layers = 1;
  c.encoder_ffn = 32;
  c.time_layers = 1;
  c.time_ffn = 32;
  c.window = 4;
  c.timestep_buckets = 64;
  c.layout = layout;
  return c;
}

}  // namespace odm::test
