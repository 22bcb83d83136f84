// What odm's benchmark binaries share besides main(): seeded normal random inputs.
#pragma once

#include <random>

#include "odm/core/eigen.hpp"
#include "odm/core/error.hpp"

namespace odm::bench {

using Mat = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

inline Mat random(Index r, Index c, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<float> n;
  Mat m(r, c);
  for (Index i = 0; i < m.size(); ++i) m.data()[i] = n(rng);
  return m;
}

}  // namespace odm::bench
