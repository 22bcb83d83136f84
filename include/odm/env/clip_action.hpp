// ClipAction<E>: clips each action entry to the body's [action_low, action_high] before the inner
// environment sees it. The agent keeps (and stores for its PPO update) the unclipped action, as
// SB3 does; NaN and infinity are refused before clipping, so they are never hidden by it.
#pragma once

#include <algorithm>
#include <cstdint>
#include <span>
#include <utility>
#include <vector>

#include "odm/env/environment.hpp"
#include "odm/env/snapshot.hpp"

namespace odm::env {

template <class E>
class ClipAction {
  static_assert(check_environment<E>());

 public:
  explicit ClipAction(E inner)
      : inner_(std::move(inner)), clipped_(std::size_t(inner_.morphology().flat_action_size())) {}

  const Morphology& morphology() const { return inner_.morphology(); }
  const Observation& reset(std::uint64_t seed) { return inner_.reset(seed); }

  const Step& step(std::span<const double> action) {
    const Morphology& m = inner_.morphology();
    check_action(m, action);
    for (std::size_t i = 0; i < clipped_.size(); ++i)
      clipped_[i] = std::clamp(action[i], m.action_low[Index(i)], m.action_high[Index(i)]);
    return inner_.step(clipped_);
  }

  // The action the inner environment received in the last step.
  std::span<const double> last_clipped_action() const { return clipped_; }
  void save_snapshot(io::StateWriter& w) const
    requires Snapshottable<E>
  {
    inner_.save_snapshot(w);
  }
  const Observation& load_snapshot(io::StateReader& r)
    requires Snapshottable<E>
  {
    return inner_.load_snapshot(r);
  }

  E& inner() { return inner_; }
  const E& inner() const { return inner_; }

 private:
  E inner_;
  std::vector<double> clipped_;
};

}  // namespace odm::env
