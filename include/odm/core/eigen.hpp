// Eigen, included in one place for all of odm, with the configuration odm relies on.
#pragma once

#include <Eigen/Core>

static_assert(EIGEN_VERSION_AT_LEAST(3, 4, 0), "odm needs Eigen 3.4 or later");
