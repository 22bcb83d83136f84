// TimeLimit<E>: truncates an episode after `max_steps` steps (Gymnasium's TimeLimit).
//
// The step that reaches the limit reports truncated = true (terminated keeps the inner value, so
// both can be true, as in Gymnasium); a further step() without reset() is a UsageError.
#pragma once

#include <cstdint>
#include <span>
#include <string>
#include <utility>

#include "odm/env/environment.hpp"
#include "odm/env/snapshot.hpp"

namespace odm::env {

template <class E>
class TimeLimit {
  static_assert(check_environment<E>());

 public:
  TimeLimit(E inner, Index max_steps) : inner_(std::move(inner)), max_steps_(max_steps) {
    if (max_steps < 1)
      throw ValueError("odm::env::TimeLimit: max_steps must be at least 1, got " +
                       std::to_string(max_steps));
  }

  const Morphology& morphology() const { return inner_.morphology(); }

  const Observation& reset(std::uint64_t seed) {
    const Observation& o = inner_.reset(seed);
    elapsed_ = 0;
    ended_ = false;
    return o;
  }

  const Step& step(std::span<const double> action) {
    if (ended_)
      throw UsageError("odm::env::TimeLimit: step() after the episode of body '" +
                       inner_.morphology().name + "' ended; call reset()");
    step_ = inner_.step(action);  // same sizes every step: copies without allocating
    ++elapsed_;
    if (elapsed_ >= max_steps_) step_.truncated = true;
    ended_ = step_.done();
    return step_;
  }

  void save_snapshot(io::StateWriter& w) const
    requires Snapshottable<E>
  {
    inner_.save_snapshot(w);
    w.u64("time_limit.elapsed", std::uint64_t(elapsed_));
  }
  const Observation& load_snapshot(io::StateReader& r)
    requires Snapshottable<E>
  {
    const Observation& o = inner_.load_snapshot(r);
    elapsed_ = r.count("time_limit.elapsed", max_steps_ - 1);  // a step short of the limit at most
    ended_ = false;
    return o;
  }

  Index max_steps() const { return max_steps_; }
  Index elapsed_steps() const { return elapsed_; }
  E& inner() { return inner_; }
  const E& inner() const { return inner_; }

 private:
  E inner_;
  Index max_steps_;
  Index elapsed_ = 0;
  bool ended_ = false;
  Step step_;
};

}  // namespace odm::env
