// MultiBodyEnv: N copies over a set of different bodies that share one padded layout
// (padded_layout.hpp), so one policy trains online on all of them at once, as MetaMorph trains on
// its 100 Unimal bodies (docs/design/0068).
//
// Which body a copy runs is MetaMorph's rule (its MultiEnvWrapper and task sampling): at every
// episode start the copy takes a body drawn from a distribution over the bodies, uniform unless
// set_sampling_weights() says otherwise (MetaMorph's "balanced" strategy weighs bodies by
// 1000 / mean episode length). Ours: the first episode of copy i is body i mod B, so every body
// runs from the start when N >= B; the later draws come from copy i's own RNG.
//
// It is a VectorEnvironment with VectorEnv's autoreset rule (0011) and seeding (copy i reset
// with seed + i, later episodes from its RNG), over the layout's Morphology: the observations are
// padded (proprioception, exteroception, token and action flags), the actions are the K m slots,
// of which each copy hands its body the ones it has, clipped to the body's own bounds.
// Environments are pooled per body and reused: a copy that switches bodies returns its
// environment and takes a free one of the new body, building one only when none is free: a
// body never has more environments than there are copies, and once each body has as many as it
// ever runs at once, nothing more is built. Finished episodes are kept with their body (take_episodes) for
// per-body returns. Snapshots keep each copy's body, RNG and environment: exact resume.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <exception>
#include <functional>
#include <memory>
#include <mutex>
#include <random>
#include <span>
#include <stdexcept>
#include <string>
#include <vector>

#include "odm/core/thread_pool.hpp"
#include "odm/env/environment.hpp"
#include "odm/env/padded_layout.hpp"
#include "odm/env/snapshot.hpp"

namespace odm::env {

// One finished episode and the body that ran it.
struct BodyEpisode {
  Index copy = 0, body = 0;
  double episode_return = 0;
  Index length = 0;
};

template <Environment E>
class MultiBodyEnv {
 public:
  struct BodySpec {
    std::string name;
    std::function<E(Index)> make;  // called with a running instance number of that body
  };

  // tokens, slots: K and m of the layout; 0 takes the largest body's (a policy evaluated on one of
  // its bodies alone gives its training layout's). exteroception false leaves the bodies'
  // exteroception out of the layout (x = 0: MetaMorph on flat ground sees proprioception only).
  // Throws ValueError naming the body whose shape does not fit (more tokens than K, another n or x).
  MultiBodyEnv(std::vector<BodySpec> bodies, Index copies, int threads, Index tokens = 0,
               bool exteroception = true, Index slots = 0)
      : threads_(checked_threads(copies, threads)), exteroception_(exteroception) {
    if (bodies.empty()) throw ValueError("odm::env::MultiBodyEnv: no bodies given");
    ThreadPool::global().reserve(threads_);
    pools_.resize(bodies.size());
    for (std::size_t b = 0; b < bodies.size(); ++b) {
      Body body;
      body.name = bodies[b].name;
      body.make = std::move(bodies[b].make);
      pools_[b].push_back(std::make_unique<E>(body.make(0)));
      body.built = 1;
      body.morph = pools_[b].back()->morphology();
      body.morph.validate();
      bodies_.push_back(std::move(body));
    }
    layout_ = fit_layout(tokens, slots);
    for (Body& b : bodies_) b.flags = flags_of(b.morph);
    morph_ = layout_.morphology("bodies(" + std::to_string(bodies_.size()) + ")");
    // Each slot's bounds: the widest any body gives it ([-1, 1] where no body has the slot).
    std::vector<bool> seen(std::size_t(layout_.flat_action_size()), false);
    for (const Body& b : bodies_)
      for (Index i = 0; i < b.morph.flat_action_size(); ++i) {
        const auto [j, s] = b.morph.flat_action[std::size_t(i)];
        const Index slot = j * layout_.slots + s;
        const bool first = !seen[std::size_t(slot)];
        seen[std::size_t(slot)] = true;
        morph_.action_low[slot] = first ? b.morph.action_low[i] : std::min(morph_.action_low[slot], b.morph.action_low[i]);
        morph_.action_high[slot] = first ? b.morph.action_high[i] : std::max(morph_.action_high[slot], b.morph.action_high[i]);
      }
    morph_.validate();
    set_sampling_weights(std::vector<double>(bodies_.size(), 1.0));
    Index max_na = 0;
    for (const Body& b : bodies_) max_na = std::max(max_na, b.morph.flat_action_size());
    copies_.resize(std::size_t(copies));
    for (Copy& c : copies_) {
      c.current.resize(morph_);
      c.final.resize(morph_);
      c.action.resize(max_na);
      c.episodes.reserve(64);
    }
    rewards_.setZero(copies);
    flat_.setZero(copies, morph_.flat_obs_size());
  }
  MultiBodyEnv(const MultiBodyEnv&) = delete;
  MultiBodyEnv& operator=(const MultiBodyEnv&) = delete;

  Index size() const { return Index(copies_.size()); }
  int threads() const { return threads_; }
  const Morphology& morphology() const { return morph_; }
  const PaddedLayout& layout() const { return layout_; }
  Index bodies() const { return Index(bodies_.size()); }
  const std::string& body_name(Index b) const { return bodies_[body_at(b)].name; }
  const Morphology& body_morphology(Index b) const { return bodies_[body_at(b)].morph; }
  Index body_of(Index i) const { return copies_[at(i)].body; }  // the body copy i runs now
  // This environment's copies are copies [first, first + size()) of a data-parallel job's
  // (docs/design/0064): copy i's first episode runs body (first + i) mod B, as that copy does in
  // one process holding every copy. Its seeds come from reset(seed), which the trainer offsets.
  void set_first_copy(Index first) {
    if (first < 0) throw ValueError("odm::env::MultiBodyEnv::set_first_copy: " + std::to_string(first) + " < 0");
    first_copy_ = first;
  }
  // Environments built so far (the pool); steady state: constant.
  Index environments_built() const {
    Index n = 0;
    for (const Body& b : bodies_) n += b.built;
    return n;
  }

  // Weights for the body drawn at each episode start (non-negative, not all 0); any scale.
  void set_sampling_weights(const std::vector<double>& weights) {
    if (weights.size() != bodies_.size())
      throw ValueError("odm::env::MultiBodyEnv::set_sampling_weights: " +
                       std::to_string(weights.size()) + " weights for " +
                       std::to_string(bodies_.size()) + " bodies");
    cumulative_.assign(weights.size(), 0.0);
    double total = 0;
    for (std::size_t b = 0; b < weights.size(); ++b) {
      if (!(weights[b] >= 0) || !std::isfinite(weights[b]))
        throw ValueError("odm::env::MultiBodyEnv::set_sampling_weights: weight of body '" +
                         bodies_[b].name + "' is " + std::to_string(weights[b]) +
                         "; weights must be finite and >= 0");
      cumulative_[b] = total += weights[b];
    }
    if (!(total > 0))
      throw ValueError("odm::env::MultiBodyEnv::set_sampling_weights: all weights are 0");
    weights_ = weights;
  }
  const std::vector<double>& sampling_weights() const { return weights_; }

  void reset(std::uint64_t seed) {
    seed_ = seed;
    resetting_ = true;
    ready_ = false;
    dispatch();
    ready_ = true;
  }

  void step(const RowMatrix<double>& actions) {
    if (!ready_)
      throw UsageError(stepped_once_ ? "odm::env::MultiBodyEnv::step: a previous step failed; "
                                       "call reset() before stepping again"
                                     : "odm::env::MultiBodyEnv::step: call reset() first");
    if (actions.rows() != size() || actions.cols() != morph_.flat_action_size())
      throw ShapeError("odm::env::MultiBodyEnv::step: actions are " +
                       shape_string(actions.rows(), actions.cols()) + ", expected copies x K m = " +
                       shape_string(size(), morph_.flat_action_size()));
    actions_ = &actions;
    resetting_ = false;
    stepped_once_ = true;
    ready_ = false;
    dispatch();
    ready_ = true;
  }

  const Observation& observation(Index i) const {
    if (!ready_ && !stepped_once_) throw UsageError("odm::env::MultiBodyEnv::observation: call reset() first");
    return copies_[at(i)].current;
  }
  const Observation& final_observation(Index i) const { return copies_[at(i)].final; }
  double reward(Index i) const { return rewards_[Index(at(i))]; }
  bool terminated(Index i) const { return copies_[at(i)].terminated != 0; }
  bool truncated(Index i) const { return copies_[at(i)].truncated != 0; }
  bool diverged(Index i) const { return copies_[at(i)].diverged != 0; }
  bool done(Index i) const { return terminated(i) || truncated(i); }
  const EpisodeEnd& episode(Index i) const { return copies_[at(i)].episode; }
  const RowMatrix<double>& flat_observations() const { return flat_; }
  const Eigen::VectorXd& rewards() const { return rewards_; }

  // Moves the episodes finished since the last call to `out` (appended), copy by copy, each
  // copy's in the order they ended: the same for any thread count.
  void take_episodes(std::vector<BodyEpisode>& out) {
    for (Copy& c : copies_) {
      out.insert(out.end(), c.episodes.begin(), c.episodes.end());
      c.episodes.clear();
    }
  }

  void save_snapshot(io::StateWriter& w) const
    requires Snapshottable<E>
  {
    if (!ready_) throw UsageError("odm::env::MultiBodyEnv::save_snapshot: reset() first");
    w.u64("multi_body_env.copies", std::uint64_t(size()));
    w.u64("multi_body_env.bodies", std::uint64_t(bodies_.size()));
    w.u64("multi_body_env.seed", seed_);
    w.f64s("multi_body_env.weights", std::span<const double>(weights_.data(), weights_.size()));
    for (const Copy& c : copies_) {
      w.u64("multi_body_env.body", std::uint64_t(c.body));
      w.engine("multi_body_env.rng", c.rng);
      w.f64("multi_body_env.return", c.running_return);
      w.u64("multi_body_env.length", std::uint64_t(c.running_length));
      c.env->save_snapshot(w);
    }
  }
  void load_snapshot(io::StateReader& r)
    requires Snapshottable<E>
  {
    const std::uint64_t copies = r.u64("multi_body_env.copies");
    if (copies != std::uint64_t(size()))
      throw ValueError(r.what() + ": saved with " + std::to_string(copies) +
                       " environment copies, this run has " + std::to_string(size()));
    const std::uint64_t bodies = r.u64("multi_body_env.bodies");
    if (bodies != std::uint64_t(bodies_.size()))
      throw ValueError(r.what() + ": saved over " + std::to_string(bodies) + " bodies, this run has " +
                       std::to_string(bodies_.size()));
    ready_ = false;
    seed_ = r.u64("multi_body_env.seed");
    std::vector<double> weights(bodies_.size());
    r.f64s("multi_body_env.weights", std::span<double>(weights.data(), weights.size()));
    set_sampling_weights(weights);
    for (std::size_t i = 0; i < copies_.size(); ++i) {
      Copy& c = copies_[i];
      const Index body = r.count("multi_body_env.body", Index(bodies_.size()) - 1);
      r.engine("multi_body_env.rng", c.rng);
      c.running_return = r.f64("multi_body_env.return");
      c.running_length = r.count("multi_body_env.length", Index(1) << 53);
      switch_body(c, body);
      const Observation& o = c.env->load_snapshot(r);
      check_observation(bodies_[std::size_t(body)].morph, o);
      pad(c.body, o, c.current);
      flat_.row(Index(i)) = c.current.flat.transpose();
      rewards_[Index(i)] = 0;
      c.terminated = c.truncated = c.diverged = 0;
    }
    ready_ = true;
  }

 private:
  struct Flags {  // one body's cells in the layout
    std::vector<Index> tokens;  // K: 1 where the token is a real part
    std::vector<Index> slots;   // K m: 1 where the slot drives a joint
  };
  struct Body {
    std::string name;
    std::function<E(Index)> make;
    Morphology morph;
    Flags flags;
    Index built = 0;  // environments of this body made so far
  };
  struct Copy {
    E* env = nullptr;
    std::unique_ptr<E> owned;  // the environment this copy holds, out of its body's pool
    Index body = -1;
    std::mt19937_64 rng;
    double running_return = 0;
    Index running_length = 0;
    Observation current, final;
    EpisodeEnd episode;
    std::uint8_t terminated = 0, truncated = 0, diverged = 0;
    Eigen::VectorXd action;
    std::vector<BodyEpisode> episodes;
    std::exception_ptr error;
  };

  static int checked_threads(Index copies, int threads) {
    if (copies < 1)
      throw ValueError("odm::env::MultiBodyEnv: copies must be at least 1, got " + std::to_string(copies));
    if (threads < 1)
      throw ValueError("odm::env::MultiBodyEnv: threads must be at least 1, got " + std::to_string(threads));
    return int(std::min<Index>(copies, threads));
  }
  std::size_t at(Index i) const {
    if (i < 0 || i >= size())
      throw ValueError("odm::env::MultiBodyEnv: copy " + std::to_string(i) + " out of range [0, " +
                       std::to_string(size()) + ")");
    return std::size_t(i);
  }
  std::size_t body_at(Index b) const {
    if (b < 0 || b >= Index(bodies_.size()))
      throw ValueError("odm::env::MultiBodyEnv: body " + std::to_string(b) + " out of range [0, " +
                       std::to_string(bodies_.size()) + ")");
    return std::size_t(b);
  }

  // The tokens a body really has: the rows of its grids with any cell present.
  static Index used_tokens(const Morphology& m) {
    Index used = 0;
    for (Index k = 0; k < m.joints; ++k)
      if (m.obs_mask.row(k).any() || (m.act_per_joint > 0 && m.act_mask.row(k).any())) used = k + 1;
    return used;
  }

  PaddedLayout fit_layout(Index tokens, Index slots) const {
    const Morphology& first = bodies_.front().morph;
    PaddedLayout l{tokens, first.obs_per_joint, 0, exteroception_ ? first.extero : 0};
    Index largest = 0;
    for (const Body& b : bodies_) {
      largest = std::max(largest, used_tokens(b.morph));
      l.slots = std::max(l.slots, b.morph.act_per_joint);
    }
    if (tokens < 0)
      throw ValueError("odm::env::MultiBodyEnv: tokens must be >= 0 (0: the largest body's), got " +
                       std::to_string(tokens));
    if (tokens == 0) l.tokens = largest;
    if (slots < 0 || (slots > 0 && slots < l.slots))
      throw ValueError("odm::env::MultiBodyEnv: slots " + std::to_string(slots) + " is below a body's " +
                       std::to_string(l.slots) + " action slots per token");
    if (slots > 0) l.slots = slots;
    for (const Body& b : bodies_) {
      const std::string who = "odm::env::MultiBodyEnv: body '" + b.name + "' ";
      if (const Index used = used_tokens(b.morph); used > l.tokens)
        throw ValueError(who + "has " + std::to_string(used) + " limbs (tokens), more than the " +
                         "padding's " + std::to_string(l.tokens) + "; raise the padding or leave it out");
      if (b.morph.obs_per_joint != l.features)
        throw ValueError(who + "has " + std::to_string(b.morph.obs_per_joint) +
                         " features per token, body '" + bodies_.front().name + "' has " +
                         std::to_string(l.features) + "; a padded layout needs one n");
      if (exteroception_ && b.morph.extero != l.extero)
        throw ValueError(who + "has " + std::to_string(b.morph.extero) +
                         " exteroceptive values, body '" + bodies_.front().name + "' has " +
                         std::to_string(l.extero) + "; a padded layout needs one x");
      if (b.morph.flat_action_size() == 0) throw ValueError(who + "has no actions");
    }
    l.validate();
    return l;
  }

  Flags flags_of(const Morphology& m) const {
    Flags f;
    f.tokens.assign(std::size_t(layout_.tokens), 0);
    f.slots.assign(std::size_t(layout_.tokens * layout_.slots), 0);
    for (Index k = 0; k < std::min(m.joints, layout_.tokens); ++k)
      f.tokens[std::size_t(k)] = m.obs_mask.row(k).any() || (m.act_per_joint > 0 && m.act_mask.row(k).any());
    for (const auto& [j, s] : m.flat_action) f.slots[std::size_t(j * layout_.slots + s)] = 1;
    return f;
  }

  // A body's observation in the layout: grid rows into the first tokens, flags after.
  void pad(Index body, const Observation& o, Observation& out) const {
    const Body& b = bodies_[std::size_t(body)];
    const Index K = layout_.tokens, n = layout_.features, x = layout_.extero;
    out.joints.setZero();
    const Index rows = std::min(b.morph.joints, K);
    out.joints.topRows(rows) = o.joints.topRows(rows);
    if (x > 0) out.extero.head(x) = o.extero;
    for (Index k = 0; k < K; ++k) out.extero[x + k] = double(b.flags.tokens[std::size_t(k)]);
    for (Index s = 0; s < K * layout_.slots; ++s) out.extero[x + K + s] = double(b.flags.slots[std::size_t(s)]);
    out.flat.head(K * n) = Eigen::Map<const Eigen::VectorXd>(out.joints.data(), K * n);
    out.flat.tail(out.extero.size()) = out.extero;
  }

  Index draw_body(std::mt19937_64& rng) const {
    const double u = double(rng() >> 11) * 0x1.0p-53 * cumulative_.back();
    const auto it = std::upper_bound(cumulative_.begin(), cumulative_.end(), u);
    return std::min<Index>(Index(it - cumulative_.begin()), Index(cumulative_.size()) - 1);
  }

  // Returns the copy's environment to its body's pool and takes one of `body`.
  void switch_body(Copy& c, Index body) {
    if (c.body == body && c.env != nullptr) return;
    std::lock_guard<std::mutex> lock(pool_mutex_);
    if (c.owned) pools_[std::size_t(c.body)].push_back(std::move(c.owned));
    auto& pool = pools_[std::size_t(body)];
    if (pool.empty()) {
      Body& b = bodies_[std::size_t(body)];
      pool.push_back(std::make_unique<E>(b.make(b.built++)));
    }
    c.owned = std::move(pool.back());
    pool.pop_back();
    c.env = c.owned.get();
    c.body = body;
  }

  void begin_episode(Index i, Index body, std::uint64_t seed) {
    Copy& c = copies_[std::size_t(i)];
    switch_body(c, body);
    const Observation& first = c.env->reset(seed);
    check_observation(bodies_[std::size_t(body)].morph, first);
    pad(body, first, c.current);
    c.running_return = 0;
    c.running_length = 0;
    flat_.row(i) = c.current.flat.transpose();
  }

  void reset_copy(Index i) {
    Copy& c = copies_[std::size_t(i)];
    c.rng.seed(seed_ + std::uint64_t(i));
    begin_episode(i, (first_copy_ + i) % Index(bodies_.size()), seed_ + std::uint64_t(i));
    rewards_[i] = 0;
    c.terminated = c.truncated = c.diverged = 0;
  }

  void step_copy(Index i) {
    Copy& c = copies_[std::size_t(i)];
    const Body& b = bodies_[std::size_t(c.body)];
    const Index na = b.morph.flat_action_size();
    for (Index a = 0; a < na; ++a) {
      const auto [j, s] = b.morph.flat_action[std::size_t(a)];
      const double v = (*actions_)(i, j * layout_.slots + s);
      c.action[a] = std::isfinite(v) ? std::clamp(v, b.morph.action_low[a], b.morph.action_high[a]) : v;
    }
    const Step& s = c.env->step(std::span<const double>(c.action.data(), std::size_t(na)));
    check_observation(b.morph, s.observation);
    rewards_[i] = s.reward;
    c.terminated = s.terminated || s.diverged;
    c.truncated = s.truncated;
    c.diverged = s.diverged;
    c.running_return += s.reward;
    c.running_length += 1;
    if (!s.done() && !s.diverged) {
      pad(c.body, s.observation, c.current);
      flat_.row(i) = c.current.flat.transpose();
      return;
    }
    pad(c.body, s.observation, c.final);  // before the reset reuses the environment's buffer
    c.episode = s.episode.length > 0 ? s.episode : EpisodeEnd{c.running_return, c.running_length};
    c.episodes.push_back({i, c.body, c.episode.episode_return, c.episode.length});
    const Index next = draw_body(c.rng);
    begin_episode(i, next, c.rng());
  }

  void dispatch() {
    auto one_copy = [this](Index i) {
      try {
        resetting_ ? reset_copy(i) : step_copy(i);
      } catch (...) {
        copies_[std::size_t(i)].error = std::current_exception();
      }
    };
    ThreadPool::global().run_claimed(threads_, size(), one_copy);
    for (Index i = 0; i < size(); ++i)
      if (std::exception_ptr e = copies_[std::size_t(i)].error) {
        for (Copy& c : copies_) c.error = nullptr;
        rethrow_with_copy(e, i);
      }
  }

  [[noreturn]] void rethrow_with_copy(std::exception_ptr e, Index i) const {
    const Copy& c = copies_[std::size_t(i)];
    const std::string where = "odm::env::MultiBodyEnv copy " + std::to_string(i) + " of " +
                              std::to_string(size()) + " (body '" +
                              (c.body >= 0 ? bodies_[std::size_t(c.body)].name : std::string("?")) + "'): ";
    try {
      std::rethrow_exception(e);
    } catch (const ShapeError& x) {
      throw ShapeError(where + x.what());
    } catch (const ValueError& x) {
      throw ValueError(where + x.what());
    } catch (const UsageError& x) {
      throw UsageError(where + x.what());
    } catch (const std::exception& x) {
      throw std::runtime_error(where + x.what());
    } catch (...) {
      throw std::runtime_error(where + "unknown exception");
    }
  }

  int threads_;
  bool exteroception_;
  std::vector<Body> bodies_;
  std::vector<std::vector<std::unique_ptr<E>>> pools_;  // per body: built, free environments
  std::mutex pool_mutex_;
  PaddedLayout layout_;
  Morphology morph_;
  std::vector<double> weights_, cumulative_;
  std::vector<Copy> copies_;
  Eigen::VectorXd rewards_;
  RowMatrix<double> flat_;
  const RowMatrix<double>* actions_ = nullptr;
  std::uint64_t seed_ = 0;
  Index first_copy_ = 0;  // set_first_copy
  bool resetting_ = false, ready_ = false, stepped_once_ = false;
};

}  // namespace odm::env
