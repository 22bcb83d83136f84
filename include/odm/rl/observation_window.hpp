// ObservationWindow: storage for B context windows of H steps, allocated once, that hands a
// policy its ObservationBatch (the view). The rollout buffer fills one per step for acting and
// PPO one per minibatch; the layout is ObservationBatch's (policy.hpp, docs/design/0041).
#pragma once

#include "odm/rl/policy.hpp"

namespace odm::rl {

template <class S>
class ObservationWindow {
 public:
  ObservationWindow(const env::Morphology& morphology, Index batch, Index context)
      : morphology_(&morphology) {
    if (batch < 1 || context < 1)
      throw ValueError("odm::rl::ObservationWindow: batch and context must be >= 1 (got " +
                       std::to_string(batch) + ", " + std::to_string(context) + ")");
    flat.setZero(batch * context, morphology.flat_obs_size());
    previous_actions.setZero(context > 1 ? batch * context : 0, morphology.flat_action_size());
    valid.setConstant(batch, context, true);
    timesteps.setZero(batch, context);
  }

  // One-step windows over given rows (B x n_s): what an MLP reads, for tests and tools.
  template <class D>
  static ObservationWindow single_step(const env::Morphology& morphology,
                                       const Eigen::MatrixBase<D>& rows) {
    ObservationWindow w(morphology, rows.rows(), 1);
    w.flat = rows.template cast<S>();
    return w;
  }

  Index batch() const { return valid.rows(); }
  Index context() const { return valid.cols(); }
  ObservationBatch<S> view() const { return {*morphology_, flat, previous_actions, valid, &timesteps}; }

  RowMatrix<S> flat;              // (B H) x n_s
  RowMatrix<S> previous_actions;  // (B H) x n_a, 0 rows when H = 1
  RowMatrix<bool> valid;          // B x H
  RowMatrix<Index> timesteps;     // B x H: step of its episode where valid, else 0

 private:
  const env::Morphology* morphology_;
};

}  // namespace odm::rl
