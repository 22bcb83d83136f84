// N copies' ODM windows that move one step per call, as acting sees them in a rollout: the
// oldest step leaves, a new one (from a pool of 64 random steps) arrives; every copy's episode
// is older than the window. For bench_model's and profile_model's acting cases.
#pragma once

#include <algorithm>

#include "odm/env/morphology.hpp"
#include "support/model_fixture.hpp"

namespace odm::bench {

template <class S>
struct RollingWindows {
  test::BatchData<S> data, pool;
  Index N, T, K, next = 0;
  RollingWindows(const env::Morphology& body, Index copies, Index window)
      : data(body, copies, window, 5, 0), pool(body, 1, 64, 6, 0), N(copies), T(window),
        K(body.joints) {}
  void advance() {
    for (Index b = 0; b < N; ++b) {
      auto shift = [&](RowMatrix<S>& x, Index rows_per_step) {
        S* base = x.data() + b * T * rows_per_step * x.cols();
        std::copy(base + rows_per_step * x.cols(), base + T * rows_per_step * x.cols(), base);
      };
      shift(data.observations, K), shift(data.previous_actions, K), shift(data.exteroception, 1);
      const Index r = b * T + T - 1, p = (next++) % 64;
      data.observations.middleRows(r * K, K) = pool.observations.middleRows(p * K, K);
      data.previous_actions.middleRows(r * K, K) = pool.previous_actions.middleRows(p * K, K);
      if (data.exteroception.cols() > 0) data.exteroception.row(r) = pool.exteroception.row(p);
      for (Index h = 0; h < T; ++h) data.timesteps(b, h) += 1;
    }
  }
};

}  // namespace odm::bench
