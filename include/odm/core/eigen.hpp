// Eigen, included in one place for all of odm, with the configuration odm relies on.
#pragma once

#include <Eigen/Core>

static_assert(EIGEN_VERSION_AT_LEAST(3, 4, 0), "odm needs Eigen 3.4 or later");

namespace odm {

// A dynamic row-major matrix: odm's layout for batches (one row per sample, copy or step),
// observations grids and masks (docs/design/0005).
template <class T>
using RowMatrix = Eigen::Matrix<T, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

}  // namespace odm
