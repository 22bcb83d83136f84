// WindowSampler: batches of T_w-step windows from one dataset or a weighted mixture of several.
//
// A draw picks a dataset by weight, then a step uniformly among its steps; the window is the T_w
// steps ending at that step. Steps before the episode's start are padding, at the front of the
// window (Decision Transformer's left padding): zeros, mask false, timestep 0. Each real step
// carries its return-to-go (the sum of the episode's rewards from it on, times return_scale) and
// its timestep within the episode. Observations and actions come flat and as per-joint grids
// through the dataset's Morphology. All buffers are sized at construction: sample() allocates
// nothing, and the same seed gives the same batches with every standard library (the draws use
// the raw 64-bit mt19937_64 stream, never std:: distributions).
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <random>
#include <string>
#include <vector>

#include "odm/core/eigen.hpp"
#include "odm/core/error.hpp"
#include "odm/data/dataset.hpp"
#include "odm/io/state_stream.hpp"

namespace odm::data {

struct WindowSamplerConfig {
  Index batch = 64;                     // B windows per batch
  Index window = 10;                    // T_w steps per window
  double return_scale = 1.0;            // returns-to-go are multiplied by this (DT: 1 / 1000)
  bool normalize_observations = false;  // (obs - mean) / std with each dataset's statistics
  std::uint64_t seed = 0;
};

// One batch. Row b * T_w + t of the per-step matrices is window b's step t (t = T_w - 1 is the
// drawn step). Bodies of a mixture may differ in K, n_s and n_a: each body fills its own K joints
// and its own flat widths, the rest stays 0 (the dataset's Morphology says which cells exist).
struct WindowBatch {
  Index batch = 0, window = 0;
  RowMatrix<double> observations;     // (B T_w) x max n_s
  RowMatrix<double> actions;          // (B T_w) x max n_a
  RowMatrix<double> obs_grid;         // (B T_w) x (max K * n): joint k's feature f at k * n + f
  RowMatrix<double> extero;           // (B T_w) x x
  RowMatrix<double> act_grid;         // (B T_w) x (max K * m): joint k's slot s at k * m + s
  RowMatrix<double> rewards;          // B x T_w
  RowMatrix<double> returns_to_go;    // B x T_w
  RowMatrix<std::int64_t> timesteps;  // B x T_w: step within the episode, 0 where padded
  RowMatrix<bool> mask;               // B x T_w: true for a real step, false for padding
  std::vector<Index> source;          // B: index of the dataset each window came from
  std::vector<Index> last_row;        // B: that dataset's row of the window's last step
};

class WindowSampler {
 public:
  WindowSampler(const Dataset& dataset, WindowSamplerConfig config)
      : WindowSampler(std::vector<const Dataset*>{&dataset}, {1.0}, config) {}

  // A mixture: dataset d is drawn with probability weights[d] / sum(weights). The bodies must
  // share n, m and x (the token format); K may differ.
  WindowSampler(std::vector<const Dataset*> datasets, std::vector<double> weights,
                WindowSamplerConfig config)
      : cfg_(config), rng_(config.seed) {
    const std::string op = "odm::data::WindowSampler";
    if (datasets.empty()) throw ValueError(op + ": no datasets");
    if (weights.size() != datasets.size())
      throw ValueError(op + ": " + std::to_string(weights.size()) + " weights for " +
                       std::to_string(datasets.size()) + " datasets");
    if (cfg_.batch <= 0 || cfg_.window <= 0)
      throw ValueError(op + ": batch " + std::to_string(cfg_.batch) + " and window " +
                       std::to_string(cfg_.window) + " must be positive");
    if (!std::isfinite(cfg_.return_scale))
      throw ValueError(op + ": return_scale must be finite");
    double total = 0;
    Index max_k = 0, max_ns = 0, max_na = 0;
    for (std::size_t d = 0; d < datasets.size(); ++d) {
      const Dataset& ds = *datasets[d];
      const std::string name = "dataset " + std::to_string(d) + " ('" + ds.body.name + "')";
      if (!(weights[d] > 0) || !std::isfinite(weights[d]))
        throw ValueError(op + ": weight " + std::to_string(d) + " is " +
                         std::to_string(weights[d]) + " (must be positive and finite)");
      if (ds.steps() == 0) throw ValueError(op + ": " + name + " has no steps");
      if (ds.statistics.obs_mean.size() != ds.body.flat_obs_size())
        throw ValueError(op + ": " + name + " has no statistics (call Dataset::finish())");
      const auto& b0 = datasets[0]->body;
      if (ds.body.obs_per_joint != b0.obs_per_joint || ds.body.act_per_joint != b0.act_per_joint ||
          ds.body.extero != b0.extero)
        throw ValueError(op + ": " + name + " has n, m, x = " +
                         std::to_string(ds.body.obs_per_joint) + ", " +
                         std::to_string(ds.body.act_per_joint) + ", " +
                         std::to_string(ds.body.extero) + "; dataset 0 has " +
                         std::to_string(b0.obs_per_joint) + ", " + std::to_string(b0.act_per_joint) +
                         ", " + std::to_string(b0.extero));
      total += weights[d];
      cumulative_.push_back(total);
      max_k = std::max(max_k, ds.body.joints);
      max_ns = std::max(max_ns, ds.body.flat_obs_size());
      max_na = std::max(max_na, ds.body.flat_action_size());
      sources_.push_back(prepare(ds));
    }
    n_ = datasets[0]->body.obs_per_joint;
    m_ = datasets[0]->body.act_per_joint;
    const Index B = cfg_.batch, T = cfg_.window, x = datasets[0]->body.extero;
    batch_.batch = B;
    batch_.window = T;
    batch_.observations.setZero(B * T, max_ns);
    batch_.actions.setZero(B * T, max_na);
    batch_.obs_grid.setZero(B * T, max_k * n_);
    batch_.extero.setZero(B * T, x);
    batch_.act_grid.setZero(B * T, max_k * m_);
    batch_.rewards.setZero(B, T);
    batch_.returns_to_go.setZero(B, T);
    batch_.timesteps.setZero(B, T);
    batch_.mask.setConstant(B, T, false);
    batch_.source.assign(std::size_t(B), 0);
    batch_.last_row.assign(std::size_t(B), 0);
  }

  // The next batch (a reference to the sampler's buffers, overwritten by the next call).
  const WindowBatch& sample() {
    for (Index b = 0; b < cfg_.batch; ++b) {
      const Index d = draw_dataset();
      const Index row = uniform_index(sources_[std::size_t(d)].data->steps());
      fill(b, d, row);
    }
    return batch_;
  }

  const WindowBatch& batch() const { return batch_; }
  const WindowSamplerConfig& config() const { return cfg_; }

  // The draw position, for a run that must resume bit for bit (the batches after load_state are
  // the ones the saved sampler would have drawn next), and a restart of the stream (a fixed
  // validation set drawn the same way every time).
  void save_state(io::StateWriter& w, std::string_view name = "window_sampler") const {
    w.engine(name, rng_);
  }
  void load_state(io::StateReader& r, std::string_view name = "window_sampler") {
    r.engine(name, rng_);
  }
  void reseed(std::uint64_t seed) { rng_.seed(seed); }

 private:
  struct Source {
    const Dataset* data;
    std::vector<Index> episode_start;  // per row: the row where its episode starts
    std::vector<double> return_to_go;  // per row, unscaled
    Eigen::VectorXd inv_std;           // 1 / obs_std, 1 where the std is 0 (a constant entry)
  };

  static Source prepare(const Dataset& ds) {
    Source s{&ds, {}, {}, {}};
    const Index n = ds.steps();
    s.episode_start.resize(std::size_t(n));
    s.return_to_go.resize(std::size_t(n));
    for (Index i = 0; i < n; ++i)
      s.episode_start[std::size_t(i)] =
          (i == 0 || ds.episode_ends_at(i - 1)) ? i : s.episode_start[std::size_t(i - 1)];
    double acc = 0;
    for (Index i = n - 1; i >= 0; --i) {
      if (ds.episode_ends_at(i)) acc = 0;
      acc += double(ds.rewards[i]);
      s.return_to_go[std::size_t(i)] = acc;
    }
    s.inv_std = ds.statistics.obs_std.unaryExpr([](double v) { return v > 0 ? 1.0 / v : 1.0; });
    return s;
  }

  __extension__ typedef unsigned __int128 U128;  // GCC and Clang; __extension__ for -Wpedantic

  // Uniform in [0, n) from the raw stream, without modulo bias (Lemire's multiply and reject).
  Index uniform_index(Index n) {
    const auto range = std::uint64_t(n);
    const std::uint64_t threshold = (0 - range) % range;
    for (;;) {
      const U128 p = U128(rng_()) * range;
      if (std::uint64_t(p) >= threshold) return Index(p >> 64);
    }
  }

  Index draw_dataset() {
    if (cumulative_.size() == 1) return 0;
    const double u = double(rng_() >> 11) * 0x1.0p-53 * cumulative_.back();
    const auto it = std::upper_bound(cumulative_.begin(), cumulative_.end(), u);
    return std::min(Index(it - cumulative_.begin()), Index(cumulative_.size()) - 1);
  }

  void fill(Index b, Index d, Index last) {
    const Source& src = sources_[std::size_t(d)];
    const Dataset& ds = *src.data;
    const env::Morphology& body = ds.body;
    const Index T = cfg_.window, start = src.episode_start[std::size_t(last)];
    const Index ns = body.flat_obs_size(), na = body.flat_action_size();
    batch_.source[std::size_t(b)] = d;
    batch_.last_row[std::size_t(b)] = last;
    for (Index t = 0; t < T; ++t) {
      const Index r = b * T + t, row = last - (T - 1 - t);
      batch_.observations.row(r).setZero();
      batch_.actions.row(r).setZero();
      batch_.obs_grid.row(r).setZero();
      batch_.extero.row(r).setZero();
      batch_.act_grid.row(r).setZero();
      if (row < start) {
        batch_.rewards(b, t) = batch_.returns_to_go(b, t) = 0;
        batch_.timesteps(b, t) = 0;
        batch_.mask(b, t) = false;
        continue;
      }
      for (Index j = 0; j < ns; ++j) {
        double v = double(ds.observations(row, j));
        if (cfg_.normalize_observations)
          v = (v - ds.statistics.obs_mean[j]) * src.inv_std[j];
        batch_.observations(r, j) = v;
        const env::FlatObsEntry& e = body.flat_obs[std::size_t(j)];
        if (e.source == env::FlatObsEntry::Source::joint)
          batch_.obs_grid(r, e.joint * n_ + e.feature) = v;
        else
          batch_.extero(r, e.feature) = v;
      }
      for (Index j = 0; j < na; ++j) {
        const double a = double(ds.actions(row, j));
        batch_.actions(r, j) = a;
        const auto [k, s] = body.flat_action[std::size_t(j)];
        batch_.act_grid(r, k * m_ + s) = a;
      }
      batch_.rewards(b, t) = double(ds.rewards[row]);
      batch_.returns_to_go(b, t) = src.return_to_go[std::size_t(row)] * cfg_.return_scale;
      batch_.timesteps(b, t) = row - start;
      batch_.mask(b, t) = true;
    }
  }

  WindowSamplerConfig cfg_;
  std::mt19937_64 rng_;
  std::vector<double> cumulative_;
  std::vector<Source> sources_;
  Index n_ = 0, m_ = 0;
  WindowBatch batch_;
};

}  // namespace odm::data
