// Shared helpers for odm's tests: seeded random matrices and a gradient-check assertion.
#pragma once

#include <gtest/gtest.h>

#include <random>

#include "odm/ad.hpp"
#include "odm/ad/gradient_check.hpp"

namespace odm::test {

inline Eigen::MatrixXd random_matrix(Index rows, Index cols, unsigned seed, double lo = -1,
                                     double hi = 1) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(lo, hi);
  Eigen::MatrixXd m(rows, cols);
  for (Index i = 0; i < m.size(); ++i) m.data()[i] = u(rng);
  return m;
}

// Random values at least `margin` away from each kink, so central differences never straddle one.
inline Eigen::MatrixXd away_from(Eigen::MatrixXd m, std::initializer_list<double> kinks,
                                 double margin = 1e-2) {
  for (Index i = 0; i < m.size(); ++i)
    for (double k : kinks) {
      double& v = m.data()[i];
      if (std::abs(v - k) < margin) v = k + (v < k ? -margin : margin) * 2;
    }
  return m;
}

#define ODM_EXPECT_GRADIENTS(build, leaves)                                          \
  do {                                                                               \
    const auto odm_report_ = ::odm::ad::check_gradients((build), (leaves));          \
    EXPECT_TRUE(odm_report_.ok) << odm_report_.message;                              \
  } while (0)

}  // namespace odm::test
