// IterationStats: one PPO iteration's numbers, named as SB3 logs them (time/..., rollout/...,
// train/...), and RecentEpisodes, the window of finished episodes behind ep_rew_mean.
#pragma once

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include "odm/env/morphology.hpp"
#include "odm/io/state_stream.hpp"

namespace odm::rl {

struct IterationStats {
  long iteration = 0;             // 1-based
  long total_timesteps = 0;       // time/total_timesteps
  double fps = 0;                 // time/fps: steps per second since the first iteration
  double time_elapsed = 0;        // time/time_elapsed, seconds
  double ep_rew_mean = std::numeric_limits<double>::quiet_NaN();  // rollout/ep_rew_mean (last 100)
  double ep_len_mean = std::numeric_limits<double>::quiet_NaN();  // rollout/ep_len_mean
  long episodes = 0;              // episodes finished so far
  double approx_kl = 0;           // train/approx_kl
  double clip_fraction = 0;       // train/clip_fraction
  double entropy_loss = 0;        // train/entropy_loss (minus the mean entropy)
  double value_loss = 0;          // train/value_loss
  double policy_gradient_loss = 0;  // train/policy_gradient_loss (minus the clipped surrogate)
  double kl_penalty = 0;          // mean KL(old || new) when beta != 0
  double loss = 0;                // train/loss, the last minibatch's (what was minimised)
  double auxiliary_loss = std::numeric_limits<double>::quiet_NaN();  // the policy's own loss
                                  // (ODM finetuning: L_pretrain), mean over minibatches; NaN: none
  double explained_variance = 0;  // train/explained_variance
  double learning_rate = 0;       // train/learning_rate
  double std = 0;                 // train/std: mean of exp(log_std)
  double clip_range = 0;          // train/clip_range
  long n_updates = 0;             // train/n_updates: epochs so far (SB3 counts so)
  int epochs_run = 0;             // < epochs when approx-KL stopped the iteration early
  double rollout_seconds = 0;     // this iteration's time in the rollout (environment + acting)
  double env_seconds = 0;         // ... of it in the environment's step (physics and its wrappers)
  double acting_seconds = 0;      // ... of it in the policy's acting forward and the sampling
  double update_seconds = 0;      // ... and in the update (GAE excluded: it is in the rollout)
};

// The last 100 finished episodes (SB3's ep_info_buffer), a ring allocated once, and the count of
// all episodes so far.
class RecentEpisodes {
 public:
  static constexpr std::size_t kCapacity = 100;

  RecentEpisodes() : ring_(kCapacity) {}

  void add(const env::EpisodeEnd& e) {
    ring_[next_] = e;
    next_ = (next_ + 1) % kCapacity;
    count_ = std::min(count_ + 1, kCapacity);
    ++episodes_;
  }
  long episodes() const { return episodes_; }
  void set_episodes(long n) { episodes_ = n; }

  // ep_rew_mean and ep_len_mean into stats (left as they are while no episode has ended).
  void summarize(IterationStats& stats) const {
    stats.episodes = episodes_;
    if (count_ == 0) return;
    double ret = 0, len = 0;
    for (std::size_t k = 0; k < count_; ++k)
      ret += ring_[k].episode_return, len += double(ring_[k].length);
    stats.ep_rew_mean = ret / double(count_);
    stats.ep_len_mean = len / double(count_);
  }

  // The ring for an exact resume (the episode count is the caller's field).
  void save(io::StateWriter& w) const {
    w.u64("ppo.recent_next", next_);
    w.u64("ppo.recent_count", count_);
    for (std::size_t k = 0; k < count_; ++k) {
      w.f64("ppo.recent_return", ring_[k].episode_return);
      w.u64("ppo.recent_length", std::uint64_t(ring_[k].length));
    }
  }
  void load(io::StateReader& r) {
    next_ = std::size_t(r.count("ppo.recent_next", std::int64_t(kCapacity) - 1));
    count_ = std::size_t(r.count("ppo.recent_count", std::int64_t(kCapacity)));
    if (count_ < kCapacity && next_ != count_)  // the ring fills in order
      throw ValueError(r.what() + ": recent-episode ring at " + std::to_string(next_) + " with " +
                       std::to_string(count_) + " episodes");
    for (std::size_t k = 0; k < count_; ++k) {
      ring_[k].episode_return = r.f64("ppo.recent_return");
      ring_[k].length = r.count("ppo.recent_length", Index(1) << 53);
    }
  }

 private:
  std::vector<env::EpisodeEnd> ring_;
  std::size_t next_ = 0, count_ = 0;
  long episodes_ = 0;
};

}  // namespace odm::rl
