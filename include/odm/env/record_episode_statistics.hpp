// RecordEpisodeStatistics<E>: fills Step::episode (undiscounted return and length) at the end of
// each episode. If the inner environment already filled it (length > 0), its numbers are kept,
// so stacking this wrapper twice or over a body that counts for itself cannot disagree.
// It also keeps the last finished episode for callers that step a single environment.
#pragma once

#include <cstdint>
#include <span>
#include <utility>

#include "odm/env/environment.hpp"
#include "odm/env/snapshot.hpp"

namespace odm::env {

template <class E>
class RecordEpisodeStatistics {
  static_assert(check_environment<E>());

 public:
  explicit RecordEpisodeStatistics(E inner) : inner_(std::move(inner)) {}

  const Morphology& morphology() const { return inner_.morphology(); }

  const Observation& reset(std::uint64_t seed) {
    const Observation& o = inner_.reset(seed);
    return_ = 0;
    length_ = 0;
    return o;
  }

  const Step& step(std::span<const double> action) {
    step_ = inner_.step(action);
    return_ += step_.reward;
    length_ += 1;
    if (step_.done() || step_.diverged) {
      if (step_.episode.length <= 0) step_.episode = {return_, length_};
      last_ = step_.episode;
      ++episodes_;
      return_ = 0;
      length_ = 0;
    } else {
      step_.episode = {};
    }
    return step_;
  }

  // Snapshot: the episode in flight (last_episode() and episodes() describe finished ones and
  // start again from a restore).
  void save_snapshot(io::StateWriter& w) const
    requires Snapshottable<E>
  {
    inner_.save_snapshot(w);
    w.f64("episode_statistics.return", return_);
    w.u64("episode_statistics.length", std::uint64_t(length_));
  }
  const Observation& load_snapshot(io::StateReader& r)
    requires Snapshottable<E>
  {
    const Observation& o = inner_.load_snapshot(r);
    return_ = r.f64("episode_statistics.return");
    length_ = r.count("episode_statistics.length", kMaxLength);
    return o;
  }

  const EpisodeEnd& last_episode() const { return last_; }  // valid once episodes() > 0
  Index episodes() const { return episodes_; }
  E& inner() { return inner_; }
  const E& inner() const { return inner_; }

 private:
  static constexpr Index kMaxLength = Index(1) << 53;  // where a double stops counting exactly
  E inner_;
  Step step_;
  double return_ = 0;
  Index length_ = 0;
  EpisodeEnd last_;
  Index episodes_ = 0;
};

}  // namespace odm::env
