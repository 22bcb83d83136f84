// Small bodies and environments for the rl tests, independent of the env library's bodies.
#pragma once

#include <cmath>
#include <random>
#include <span>
#include <string>

#include "odm/env/environment.hpp"

namespace odm::test {

// One joint carrying every observation feature and every action slot, no exteroception.
inline env::Morphology flat_morphology(const std::string& name, Index obs, Index act,
                                       double low = -1, double high = 1) {
  env::Morphology m;
  m.name = name;
  m.joints = 1;
  m.obs_per_joint = obs;
  m.act_per_joint = act;
  m.obs_mask = RowMatrix<bool>::Constant(1, obs, true);
  m.act_mask = RowMatrix<bool>::Constant(1, act, true);
  m.parent = {-1};
  m.joint_names = {"root"};
  for (Index j = 0; j < act; ++j) m.flat_action.push_back({0, j});
  for (Index f = 0; f < obs; ++f)
    m.flat_obs.push_back({env::FlatObsEntry::Source::joint, 0, f});
  m.action_low = Eigen::VectorXd::Constant(act, low);
  m.action_high = Eigen::VectorXd::Constant(act, high);
  m.validate();
  return m;
}

}  // namespace odm::test
