// The window sampler (include/odm/data/window_sampler.hpp) against a slow reference loop, entry
// by entry with padding; its draws (uniform over steps, mixture weights, seeds); no allocation
// per batch; and the Dataset's own checks. Needs only the header-only core (no HDF5).
#include "support/allocation_counter.hpp"  // first: replaces the allocators

#include <gtest/gtest.h>

#include <cmath>

#include "odm/data/window_sampler.hpp"
#include "support/data_fixtures.hpp"
#include "support/error_of.hpp"

namespace odm::data {
namespace {

using test::make_dataset;
using test::reacher_body;

// The window ending at `last` in dataset d, built the slow way: walk back to the episode's
// start, sum rewards forward to its end, place entries through the Morphology's layouts.
void expect_window_matches(const WindowBatch& batch, Index b, const Dataset& d, Index last,
                           const WindowSamplerConfig& cfg) {
  const Index T = cfg.window;
  Index start = last;
  while (start > 0 && !(d.terminals[std::size_t(start - 1)] || d.timeouts[std::size_t(start - 1)])) --start;
  Index end = last;  // one past the episode's last row
  while (end < d.steps() && !(d.terminals[std::size_t(end)] || d.timeouts[std::size_t(end)])) ++end;
  if (end < d.steps()) ++end;
  const auto& body = d.body;
  const Index n = body.obs_per_joint, m = body.act_per_joint;
  for (Index t = 0; t < T; ++t) {
    const Index row = last - T + 1 + t, r = b * T + t;
    const bool real = row >= start;
    SCOPED_TRACE("window " + std::to_string(b) + " step " + std::to_string(t) + " row " + std::to_string(row));
    ASSERT_EQ(batch.mask(b, t), real);
    if (!real) {
      EXPECT_EQ(batch.timesteps(b, t), 0);
      EXPECT_EQ(batch.rewards(b, t), 0.0);
      EXPECT_EQ(batch.returns_to_go(b, t), 0.0);
      EXPECT_TRUE((batch.observations.row(r).array() == 0).all());
      EXPECT_TRUE((batch.actions.row(r).array() == 0).all());
      EXPECT_TRUE((batch.obs_grid.row(r).array() == 0).all());
      EXPECT_TRUE((batch.extero.row(r).array() == 0).all());
      EXPECT_TRUE((batch.act_grid.row(r).array() == 0).all());
      continue;
    }
    EXPECT_EQ(batch.timesteps(b, t), row - start);
    EXPECT_EQ(batch.rewards(b, t), double(d.rewards[row]));
    double rtg = 0;
    for (Index i = row; i < end; ++i) rtg += double(d.rewards[i]);
    EXPECT_NEAR(batch.returns_to_go(b, t), rtg * cfg.return_scale, 1e-12 * (1 + std::abs(rtg)));
    for (Index j = 0; j < batch.observations.cols(); ++j) {
      double want = 0;
      if (j < body.flat_obs_size()) {
        want = d.observations(row, j);
        if (cfg.normalize_observations) {
          const double sd = d.statistics.obs_std[j];
          want = (want - d.statistics.obs_mean[j]) / (sd > 0 ? sd : 1.0);
        }
      }
      EXPECT_NEAR(batch.observations(r, j), want, 1e-12 * (1 + std::abs(want))) << "flat obs " << j;
    }
    // Grid: every cell by its (joint, feature), found by searching the flat layout.
    for (Index k = 0; k < batch.obs_grid.cols() / n; ++k)
      for (Index f = 0; f < n; ++f) {
        double want = 0;
        for (Index j = 0; j < body.flat_obs_size(); ++j) {
          const auto& e = body.flat_obs[std::size_t(j)];
          if (e.source == env::FlatObsEntry::Source::joint && e.joint == k && e.feature == f)
            want = batch.observations(r, j);
        }
        EXPECT_EQ(batch.obs_grid(r, k * n + f), want) << "joint " << k << " feature " << f;
      }
    for (Index f = 0; f < body.extero; ++f) {
      double want = 0;
      for (Index j = 0; j < body.flat_obs_size(); ++j) {
        const auto& e = body.flat_obs[std::size_t(j)];
        if (e.source == env::FlatObsEntry::Source::extero && e.feature == f) want = batch.observations(r, j);
      }
      EXPECT_EQ(batch.extero(r, f), want) << "extero " << f;
    }
    for (Index k = 0; k < batch.act_grid.cols() / m; ++k)
      for (Index s = 0; s < m; ++s) {
        double want = 0;
        for (Index j = 0; j < body.flat_action_size(); ++j)
          if (body.flat_action[std::size_t(j)] == std::pair<Index, Index>{k, s}) want = d.actions(row, j);
        EXPECT_EQ(batch.act_grid(r, k * m + s), want) << "joint " << k << " slot " << s;
      }
    for (Index j = 0; j < batch.actions.cols(); ++j)
      EXPECT_EQ(batch.actions(r, j), j < body.flat_action_size() ? double(d.actions(row, j)) : 0.0);
  }
}

TEST(WindowSampler, MatchesReferenceLoopEntryByEntry) {
  const Dataset d = make_dataset(reacher_body(3, true), 500, 25, 7);
  for (bool normalize : {false, true}) {
    WindowSamplerConfig cfg{.batch = 64, .window = 10, .return_scale = 1e-3,
                            .normalize_observations = normalize, .seed = 3};
    WindowSampler sampler(d, cfg);
    Index padded = 0;
    for (int it = 0; it < 10; ++it) {
      const WindowBatch& batch = sampler.sample();
      for (Index b = 0; b < cfg.batch; ++b) {
        ASSERT_EQ(batch.source[std::size_t(b)], 0);
        expect_window_matches(batch, b, d, batch.last_row[std::size_t(b)], cfg);
      }
      padded += (batch.mask.array() == false).count();
    }
    EXPECT_GT(padded, 0) << "the windows must include padded ones for the test to mean anything";
  }
}

TEST(WindowSampler, MixtureOfBodiesMatchesReferenceAndWeights) {
  const Dataset a = make_dataset(reacher_body(2, false), 300, 20, 1);
  const Dataset b = make_dataset(reacher_body(4, true), 200, 30, 2);
  WindowSamplerConfig cfg{.batch = 64, .window = 6, .seed = 11};
  WindowSampler sampler({&a, &b}, {1.0, 3.0}, cfg);
  ASSERT_EQ(sampler.batch().obs_grid.cols(), 4 * 3);
  ASSERT_EQ(sampler.batch().observations.cols(), b.body.flat_obs_size());
  Index from_b = 0, total = 0;
  for (int it = 0; it < 200; ++it) {
    const WindowBatch& batch = sampler.sample();
    for (Index i = 0; i < cfg.batch; ++i) {
      const Index src = batch.source[std::size_t(i)];
      from_b += src;
      ++total;
      if (it < 5) expect_window_matches(batch, i, src ? b : a, batch.last_row[std::size_t(i)], cfg);
    }
  }
  // Binomial(total, 3/4): within 5 standard deviations.
  const double p = 0.75, sd = std::sqrt(double(total) * p * (1 - p));
  EXPECT_NEAR(double(from_b), double(total) * p, 5 * sd);
}

TEST(WindowSampler, UniformOverSteps) {
  const Dataset d = make_dataset(reacher_body(2, false), 40, 9, 5);
  WindowSampler sampler(d, {.batch = 64, .window = 3, .seed = 21});
  std::vector<double> count(40, 0.0);
  const int batches = 1000;
  for (int it = 0; it < batches; ++it) {
    const auto& batch = sampler.sample();
    for (Index last : batch.last_row) count[std::size_t(last)] += 1;
  }
  const double expected = 64.0 * batches / 40;
  double chi2 = 0;
  for (double c : count) chi2 += (c - expected) * (c - expected) / expected;
  // 39 degrees of freedom: P(chi2 > 80) < 1e-4.
  EXPECT_LT(chi2, 80.0);
}

TEST(WindowSampler, SameSeedSameBatchesOtherSeedOthers) {
  const Dataset d = make_dataset(reacher_body(3, false), 300, 20, 9);
  WindowSampler s1(d, {.seed = 4}), s2(d, {.seed = 4}), s3(d, {.seed = 5});
  for (int it = 0; it < 3; ++it) {
    const auto& b1 = s1.sample();
    const auto& b2 = s2.sample();
    const auto& b3 = s3.sample();
    EXPECT_EQ(b1.last_row, b2.last_row);
    EXPECT_EQ(b1.observations, b2.observations);
    EXPECT_EQ(b1.returns_to_go, b2.returns_to_go);
    EXPECT_NE(b1.last_row, b3.last_row);
  }
}

TEST(WindowSampler, SamplesWithoutAllocating) {
  const Dataset a = make_dataset(reacher_body(2, false), 300, 20, 1);
  const Dataset b = make_dataset(reacher_body(4, true), 200, 30, 2);
  WindowSampler sampler({&a, &b}, {1.0, 1.0}, {.batch = 64, .window = 10, .normalize_observations = true});
  sampler.sample();
  test::AllocationWindow window;
  for (int it = 0; it < 20; ++it) sampler.sample();
  EXPECT_EQ(window.count(), 0);
}

// The message of the ValueError f throws (tests/support/error_of.hpp).
template <class F>
std::string error_of(F&& f) {
  return test::error_of<ValueError>(std::forward<F>(f));
}

TEST(WindowSampler, RefusesBadConfigurationsByName) {
  const Dataset a = make_dataset(reacher_body(2, false), 50, 9, 1);
  Dataset empty = a;
  empty.observations.resize(0, a.observations.cols());
  EXPECT_NE(error_of([&] { WindowSampler({&a, &a}, {1.0, -1.0}, {}); }).find("weight 1 is -1"), std::string::npos);
  EXPECT_NE(error_of([&] { WindowSampler({&a}, {1.0, 2.0}, {}); }).find("2 weights for 1 datasets"), std::string::npos);
  EXPECT_NE(error_of([&] { WindowSampler(a, {.window = 0}); }).find("window 0"), std::string::npos);
  Dataset raw = a;
  raw.statistics = {};
  EXPECT_NE(error_of([&] { WindowSampler(raw, {}); }).find("no statistics"), std::string::npos);
  Dataset other = a;
  other.body.obs_per_joint = 4;
  EXPECT_NE(error_of([&] { WindowSampler({&a, &other}, {1.0, 1.0}, {}); }).find("n, m, x = 4, 1, 5"),
            std::string::npos);
}

TEST(Dataset, ValidateNamesKeyRowAndColumn) {
  const Dataset good = make_dataset(reacher_body(2, false), 30, 9, 1);
  Dataset d = good;
  d.observations(7, 2) = std::nanf("");
  EXPECT_NE(error_of([&] { d.validate("f.h5"); }).find("f.h5: 'observations' row 7 column 2 is nan"), std::string::npos);
  d = good;
  d.rewards[4] = INFINITY;
  EXPECT_NE(error_of([&] { d.validate("f.h5"); }).find("'rewards' row 4 column 0 is inf"), std::string::npos);
  d = good;
  d.actions.conservativeResize(29, Eigen::NoChange);
  EXPECT_NE(error_of([&] { d.validate("f.h5"); }).find("'actions' has 29 rows, 'observations' has 30"), std::string::npos);
  d = good;
  d.timeouts[3] = 2;
  EXPECT_NE(error_of([&] { d.validate("f.h5"); }).find("'timeouts' row 3 is 2"), std::string::npos);
  d = good;
  d.observations.conservativeResize(Eigen::NoChange, 3);
  EXPECT_NE(error_of([&] { d.validate("f.h5"); }).find("'observations' has 3 columns, body 'planar_reacher2' has n_s = "),
            std::string::npos);
}

TEST(Dataset, StatisticsAgainstDirectSums) {
  const Dataset d = make_dataset(reacher_body(2, false), 100, 12, 3);
  const auto starts = d.episode_starts();
  ASSERT_EQ(d.statistics.episodes, Index(starts.size()) - 1);
  double sum = 0, sq = 0;
  for (Index e = 0; e + 1 < Index(starts.size()); ++e) {
    double r = 0;
    for (Index i = starts[std::size_t(e)]; i < starts[std::size_t(e + 1)]; ++i) r += d.rewards[i];
    sum += r, sq += r * r;
  }
  const double E = double(starts.size() - 1), mean = sum / E;
  EXPECT_NEAR(d.statistics.return_mean, mean, 1e-9);
  EXPECT_NEAR(d.statistics.return_std, std::sqrt(sq / E - mean * mean), 1e-6);
  double m0 = 0;
  for (Index i = 0; i < d.steps(); ++i) m0 += d.observations(i, 0);
  EXPECT_NEAR(d.statistics.obs_mean[0], m0 / 100, 1e-12);
}

}  // namespace
}  // namespace odm::data
