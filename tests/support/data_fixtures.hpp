// Small datasets for the data tests: the planar reacher's body (optionally with its masked,
// passive wrist) and rows of exactly representable values, episodes of varied lengths that end
// by termination or timeout, the last one left open as in D4RL's files.
#pragma once

#include <random>

#include "odm/data/dataset.hpp"
#include "odm/env/planar_reacher.hpp"

namespace odm::test {

inline env::Morphology reacher_body(Index links, bool passive_wrist) {
  env::PlanarReacherConfig c;
  c.links = links;
  c.passive_wrist = passive_wrist;
  return env::PlanarReacher(c).morphology();
}

// The value of column j in row i of a column with the given salt: k / 8 - 6, exact in float32,
// the same formula as tests/data/h5py_interop.py.
inline float cell(Index i, Index j, Index salt) { return float((i * 7 + j * 13 + salt * 29) % 97) / 8.0f - 6.0f; }

// N steps; episodes of 1..max_len steps; an episode ends by termination when its index is odd.
inline data::Dataset make_dataset(const env::Morphology& body, Index n, Index max_len,
                                  std::uint64_t seed, bool with_infos = true) {
  data::Dataset d;
  d.body = body;
  d.pioneer = "test pioneer: seed " + std::to_string(seed);
  const Index ns = body.flat_obs_size(), na = body.flat_action_size();
  d.resize(n);
  for (Index i = 0; i < n; ++i) {
    for (Index j = 0; j < ns; ++j) d.observations(i, j) = cell(i, j, 1), d.next_observations(i, j) = cell(i, j, 2);
    for (Index j = 0; j < na; ++j) d.actions(i, j) = cell(i, j, 3) / 8.0f;
    d.rewards[i] = cell(i, 0, 4);
  }
  if (with_infos) {
    d.qpos.resize(n, 4);
    d.qvel.resize(n, 3);
    for (Index i = 0; i < n; ++i) {
      for (Index j = 0; j < 4; ++j) d.qpos(i, j) = cell(i, j, 5);
      for (Index j = 0; j < 3; ++j) d.qvel(i, j) = cell(i, j, 6);
    }
  }
  std::mt19937_64 rng(seed);
  Index e = 0;
  for (Index start = 0; start < n; ++e) {
    const Index len = 1 + Index(rng() % std::uint64_t(max_len));
    const Index end = start + len;
    if (end >= n) break;  // the last episode stays open
    (e % 2 ? d.terminals : d.timeouts)[std::size_t(end - 1)] = 1;
    start = end;
  }
  d.finish();
  return d;
}

}  // namespace odm::test
