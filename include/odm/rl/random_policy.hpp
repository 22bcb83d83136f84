// RandomPolicy: the paper's "Random" baseline, actions uniform in the body's action bounds.
// It has no deterministic mode: `deterministic` is accepted (so it is an Agent) and ignored.
#pragma once

#include <cmath>
#include <random>

#include "odm/rl/policy.hpp"

namespace odm::rl {

class RandomPolicy {
 public:
  explicit RandomPolicy(const env::Morphology& m) : low_(m.action_low), high_(m.action_high) {
    m.validate();
    for (Index j = 0; j < low_.size(); ++j)
      if (!std::isfinite(low_[j]) || !std::isfinite(high_[j]))
        throw ValueError("odm::rl::RandomPolicy: body '" + m.name + "' action " +
                         std::to_string(j) + " has an unbounded range; uniform needs finite bounds");
  }

  void act(const RowMatrix<double>& observations, std::mt19937_64& rng, bool /*deterministic*/,
           RowMatrix<double>& actions) const {
    if (actions.rows() != observations.rows() || actions.cols() != low_.size())
      actions.resize(observations.rows(), low_.size());
    std::uniform_real_distribution<double> u(0.0, 1.0);
    for (Index i = 0; i < actions.rows(); ++i)
      for (Index j = 0; j < actions.cols(); ++j)
        actions(i, j) = low_[j] + (high_[j] - low_[j]) * u(rng);
  }

 private:
  Eigen::VectorXd low_, high_;
};

static_assert(Agent<RandomPolicy>);

}  // namespace odm::rl
