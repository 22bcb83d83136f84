// Global gradient-norm clipping, as torch.nn.utils.clip_grad_norm_ computes it.
#pragma once

#include <cmath>
#include <vector>

#include "odm/nn/module.hpp"

namespace odm::optim {

// Scales all gradients so their joint L2 norm is at most max_norm (by max_norm / (norm + 1e-6),
// torch's factor); returns the norm before clipping. Frozen parameters, and those no graph
// touched since the last optimizer step (their gradients are stale), are left out.
// A non-finite norm is reported, not hidden: the gradients are left as they are.
template <class S>
double clip_grad_norm(const std::vector<nn::NamedParam<S>>& params, double max_norm) {
  if (!(max_norm >= 0))
    throw ValueError("odm::optim::clip_grad_norm: max_norm must be >= 0, got " +
                     std::to_string(max_norm));
  double sq = 0;
  for (const auto& p : params)
    if (!p.frozen() && p.touched())
      sq += Eigen::Map<const Eigen::Array<S, Eigen::Dynamic, 1>>(p.slot->grad, p.size())
                .template cast<double>()
                .square()
                .sum();
  const double norm = std::sqrt(sq);
  if (std::isfinite(norm) && norm > max_norm) {
    const S scale = S(max_norm / (norm + 1e-6));
    for (const auto& p : params)
      if (!p.frozen() && p.touched())
        Eigen::Map<Eigen::Array<S, Eigen::Dynamic, 1>>(p.slot->grad, p.size()) *= scale;
  }
  return norm;
}

}  // namespace odm::optim
