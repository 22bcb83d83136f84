// Ppo: the PPO trainer over any env::VectorEnvironment (VectorEnv, or it wrapped in
// NormalizeObservation / ScaleReward) and any ActorCritic.
//
// One iteration (iterate()):
//   1. rollout: T steps of the N copies; each step is one batched policy forward for all N
//      copies' context windows (GaussianActor; a window is the copy's last H steps, H the
//      policy's context length, 1 for an MLP: docs/design/0041), actions sampled with the
//      trainer's RNG, stored unclipped, clipped to the action bounds for the environment;
//   2. values of the observation after the last step and of every truncated episode's final
//      observation (batched, after the rollout, each in its window), then GAE;
//   3. epochs x minibatches: gather a random minibatch of windows (PpoMinibatch), normalise its
//      advantages, forward the PPO loss (with a policy's own loss, eta_1 L_PPO + eta_2 L_aux:
//      ODM finetuning), backward, clip the gradient norm, AdamW step, with the
//      learning rate annealed if asked; stop the epochs early when approx_kl exceeds
//      1.5 target_kl (SB3's rule).
// Data parallel (docs/design/0064): given a dist::Communicator of R ranks, each rank steps its own
// share of the copies (its env holds copies [rank N, (rank + 1) N) of the R N, and is reset with
// those copies' seeds); config.shards splits the copies into equal blocks with their own RNG
// streams, and each minibatch takes an equal share of every shard. Advantages are normalised over
// the global minibatch, approx_kl and the losses are the global means, gradients are averaged in
// one collective per step (dist::GradientAllreduce), and rank 0's parameters are broadcast at the
// start, so the replicas stay equal and a run on R ranks equals one rank with the same shards.
// A NaN or infinity in a parameter, an observation, a reward, an action, the loss or a gradient
// raises odm::ValueError naming the iteration, where it was found and which parameter. A bad
// loss or gradient is caught before its optimizer step, so no step is taken with it; a
// parameter that a step itself made non-finite is reported at the end of the update (the
// caller keeps its last good checkpoint).
// Everything is allocated in the constructor: a steady-state iteration allocates nothing.
#pragma once

#include <algorithm>
#include <chrono>
#include <cmath>
#include <concepts>
#include <cstdint>
#include <limits>
#include <memory>
#include <numbers>
#include <numeric>
#include <random>
#include <span>
#include <sstream>
#include <string>
#include <vector>

#include "odm/dist/communicator.hpp"
#include "odm/dist/gradient_allreduce.hpp"
#include "odm/env/vector_environment_concept.hpp"
#include "odm/io/state_stream.hpp"
#include "odm/optim/adam.hpp"
#include "odm/optim/clip.hpp"
#include "odm/rl/gaussian_actor.hpp"
#include "odm/rl/iteration_stats.hpp"
#include "odm/rl/observation_window.hpp"
#include "odm/rl/ppo_config.hpp"
#include "odm/rl/ppo_loss.hpp"
#include "odm/rl/ppo_minibatch.hpp"
#include "odm/rl/rollout_buffer.hpp"

namespace odm::rl {

template <env::VectorEnvironment Env, ActorCritic P>
class Ppo {
 public:
  using S = typename P::Scalar;

  Ppo(Env& env, P& policy, PpoConfig config, std::uint64_t seed,
      dist::Communicator& comm = dist::single_process())
      : env_(env), policy_(policy), config_(validated(std::move(config))), seed_(seed),
        comm_(comm), local_shards_(local_shard_count(config_, comm)),
        first_shard_(comm.rank() * local_shards_), first_copy_(Index(comm.rank()) * env.size()),
        actor_(policy, env.size()),
        buffer_(config_.steps_per_env, env.size(), env.morphology().flat_obs_size(),
                env.morphology().flat_action_size(), context_length(policy)),
        params_(policy.parameters()),
        optimizer_(params_, {.lr = config_.lr, .eps = config_.adam_eps,
                             .weight_decay = config_.weight_decay}),
        gradients_(params_, comm, kLossValues) {
    const env::Morphology& m = env.morphology();
    if (m.flat_obs_size() != policy.morphology().flat_obs_size() ||
        m.flat_action_size() != policy.morphology().flat_action_size())
      throw ShapeError("odm::rl::Ppo: the policy is for body '" + policy.morphology().name +
                       "' (" + std::to_string(policy.morphology().flat_obs_size()) + " obs, " +
                       std::to_string(policy.morphology().flat_action_size()) +
                       " actions), the environment is '" + m.name + "' (" +
                       std::to_string(m.flat_obs_size()) + ", " +
                       std::to_string(m.flat_action_size()) + ")");
    const Index samples = buffer_.samples(), ranks = comm.size();
    if (config_.minibatch > samples * ranks)
      throw ValueError("odm::rl::Ppo: minibatch " + std::to_string(config_.minibatch) +
                       " exceeds the rollout's " + std::to_string(samples * ranks) + " samples");
    if (env.size() % local_shards_ != 0)
      throw ValueError("odm::rl::Ppo: " + std::to_string(env.size()) + " copies do not split into " +
                       std::to_string(local_shards_) + " equal shards");
    copies_per_shard_ = env.size() / local_shards_;
    shard_samples_ = buffer_.steps() * copies_per_shard_;
    shard_minibatch_ = config_.minibatch / config_.shards;
    full_ = std::make_unique<Minibatch>(policy_, m, shard_minibatch_ * local_shards_, config_.loss);
    if (const Index rest = shard_samples_ % shard_minibatch_; rest > 0)
      tail_ = std::make_unique<Minibatch>(policy_, m, rest * local_shards_, config_.loss);
    rngs_.assign(std::size_t(local_shards_), std::mt19937_64());
    for (Index q = 0; q < local_shards_; ++q) rngs_[std::size_t(q)].seed(shard_seed(seed, first_shard_ + q));
    orders_.assign(std::size_t(local_shards_), std::vector<Index>(std::size_t(shard_samples_)));
    rows_.resize(std::size_t(shard_minibatch_ * local_shards_));
    gradients_.broadcast_parameters();  // every replica starts from rank 0's parameters
    env_actions_.setZero(env.size(), m.flat_action_size());
    windows_ = std::make_unique<ObservationWindow<S>>(m, env.size(), buffer_.context());
    residuals_.setZero(samples);
    finished_.reserve(std::size_t(4 * env.size()));
  }
  Ppo(const Ppo&) = delete;
  Ppo& operator=(const Ppo&) = delete;

  // Plans a run of total_timesteps (for learning-rate annealing) and runs iterations until it
  // is reached or on_iteration(stats) returns false.
  template <class F>
  void learn(long total_timesteps, F&& on_iteration) {
    plan(total_timesteps);
    while (timesteps_ < total_timesteps)
      if (!on_iteration(iterate())) break;
  }
  void plan(long total_timesteps) {
    if (total_timesteps < 1) throw ValueError("odm::rl::Ppo::plan: total_timesteps must be >= 1");
    const long per = long(buffer_.samples()) * comm_.size();  // every rank's steps count
    planned_iterations_ = (total_timesteps + per - 1) / per;
  }

  // One rollout and one update; resets the environment with the seed on the first call.
  const IterationStats& iterate() {
    using Clock = std::chrono::steady_clock;
    if ((config_.anneal_lr || config_.cosine_lr) && planned_iterations_ <= 0)
      throw UsageError("odm::rl::Ppo: anneal_lr and cosine_lr need the run's length; call plan() or learn()");
    if (!started_) {
      env_.reset(seed_ + std::uint64_t(first_copy_));
      buffer_.restart_episodes();  // windows start empty
      start_time_ = Clock::now();
      started_ = true;
    }
    ++iteration_;
    check_parameters("at the start of the iteration");
    const auto t0 = Clock::now();
    collect_rollout();
    const auto t1 = Clock::now();
    update();
    actor_.parameters_changed();  // what the acting network cached is stale now
    stats_.rollout_seconds = std::chrono::duration<double>(t1 - t0).count();
    stats_.update_seconds = std::chrono::duration<double>(Clock::now() - t1).count();
    stats_.iteration = iteration_;
    stats_.total_timesteps = timesteps_;
    stats_.time_elapsed = std::chrono::duration<double>(Clock::now() - start_time_).count();
    stats_.fps = stats_.time_elapsed > 0 ? double(timesteps_ - timesteps_at_start_) /
                                               stats_.time_elapsed
                                         : 0.0;
    return stats_;
  }

  // Continues a run from a checkpoint: counters as they were (they drive annealing and the
  // logs). The environment is reset with seed + iteration at the next iterate(): episodes that
  // were in flight when the checkpoint was written start again.
  void resume_at(long iteration, long timesteps, long n_updates) {
    set_counters(iteration, timesteps, n_updates);
    seed_ += std::uint64_t(iteration);
  }

  // The run's own state for an exact resume: counters, the sampling RNG, the recent episodes
  // behind ep_rew_mean and, for a policy of context H > 1, the last H - 1 steps the next
  // rollout's windows reach back to (nothing for an MLP). After load_state(r, /*environment_restored=*/true) the next iterate()
  // continues from the environment as it stands (restored from its snapshot) instead of
  // resetting it, so the run goes on bit for bit; with false it behaves as resume_at().
  void save_state(io::StateWriter& w) const {
    w.u64("ppo.iteration", std::uint64_t(iteration_));
    w.u64("ppo.timesteps", std::uint64_t(timesteps_));
    w.u64("ppo.n_updates", std::uint64_t(n_updates_));
    w.u64("ppo.episodes", std::uint64_t(recent_.episodes()));
    w.engine("ppo.rng", rngs_[0]);
    for (std::size_t q = 1; q < rngs_.size(); ++q) w.engine("ppo.rng.shard" + std::to_string(first_shard_ + Index(q)), rngs_[q]);
    recent_.save(w);
    buffer_.save_history(w);
  }
  void load_state(io::StateReader& r, bool environment_restored) {
    const long iteration = long(r.u64("ppo.iteration")), timesteps = long(r.u64("ppo.timesteps"));
    const long n_updates = long(r.u64("ppo.n_updates"));
    if (environment_restored) {
      set_counters(iteration, timesteps, n_updates);
      started_ = true;  // no reset at the next iterate(): the environment is where it was
      start_time_ = std::chrono::steady_clock::now();
    } else {
      resume_at(iteration, timesteps, n_updates);
    }
    recent_.set_episodes(long(r.count("ppo.episodes", std::int64_t(1) << 53)));
    r.engine("ppo.rng", rngs_[0]);
    for (std::size_t q = 1; q < rngs_.size(); ++q) r.engine("ppo.rng.shard" + std::to_string(first_shard_ + Index(q)), rngs_[q]);
    recent_.load(r);
    buffer_.load_history(r);  // without the environment it is read and then dropped at the reset
    actor_.parameters_changed();  // the parameters were loaded with this state
    recent_.summarize(stats_);
    stats_.iteration = iteration_;
    stats_.total_timesteps = timesteps_;
    stats_.n_updates = n_updates_;
  }

  // The episodes that ended in the last rollout, in order (for a per-episode log).
  struct FinishedEpisode {
    long timesteps;  // the run's step count when it ended
    Index copy;
    double episode_return;
    long length;
  };
  const std::vector<FinishedEpisode>& finished_episodes() const { return finished_; }

  long iteration() const { return iteration_; }
  long timesteps() const { return timesteps_; }
  const IterationStats& stats() const { return stats_; }
  const PpoConfig& config() const { return config_; }
  const RolloutBuffer<S>& buffer() const { return buffer_; }
  optim::AdamW<S>& optimizer() { return optimizer_; }
  // The first local shard's stream (the only one unless config.shards > ranks).
  std::mt19937_64& rng() { return rngs_[0]; }
  dist::Communicator& communicator() const { return comm_; }
  // Bytes each gradient collective carries (0 on one rank: nothing is sent).
  std::size_t allreduce_bytes() const { return comm_.size() > 1 ? gradients_.bytes() : 0; }

 private:
  void set_counters(long iteration, long timesteps, long n_updates) {
    if (iteration < 0 || timesteps < 0 || n_updates < 0)
      throw ValueError("odm::rl::Ppo: negative counters to resume at");
    iteration_ = iteration;
    timesteps_ = timesteps_at_start_ = timesteps;
    n_updates_ = n_updates;
  }

  // objective, surrogate, value loss, entropy, KL penalty, approx-KL, clip fraction, auxiliary
  static constexpr int kLossValues = 8;

  static PpoConfig validated(PpoConfig c) {
    c.validate();
    return c;
  }
  static Index local_shard_count(const PpoConfig& c, const dist::Communicator& comm) {
    if (c.shards % comm.size() != 0)
      throw ValueError("odm::rl::Ppo: shards " + std::to_string(c.shards) + " do not split over " +
                       std::to_string(comm.size()) + " ranks (shards must be a multiple of the rank count)");
    return c.shards / comm.size();
  }
  // Shard 0 draws from the seed itself, so one shard is the plain trainer; others from their own
  // well-separated streams.
  static std::uint64_t shard_seed(std::uint64_t seed, Index shard) {
    if (shard == 0) return seed;
    std::seed_seq seq{std::uint32_t(seed), std::uint32_t(seed >> 32), std::uint32_t(shard), 0x5eedu};
    std::uint64_t out[1];
    seq.generate(reinterpret_cast<std::uint32_t*>(out), reinterpret_cast<std::uint32_t*>(out) + 2);
    return out[0];
  }

  using Minibatch = PpoMinibatch<P>;

  std::string where() const { return "odm::rl::Ppo: iteration " + std::to_string(iteration_); }

  void check_parameters(const char* when) const {
    for (const auto& p : params_)
      if (!Eigen::Map<const Eigen::Array<S, Eigen::Dynamic, 1>>(p.slot->value, p.size())
               .allFinite())
        throw ValueError(where() + " " + when + ": parameter '" + p.name +
                         "' holds a NaN or infinity");
  }

  void collect_rollout() {
    const Index N = env_.size(), T = buffer_.steps();
    const env::Morphology& m = env_.morphology();
    buffer_.clear();
    finished_.clear();  // keeps its capacity
    using Clock = std::chrono::steady_clock;  // where the rollout's time goes: a few clock reads a step
    Clock::duration acting{}, stepping{};
    for (Index t = 0; t < T; ++t) {
      const RowMatrix<double>& obs = env_.flat_observations();
      if (!obs.allFinite()) throw ValueError(where() + ", step " + std::to_string(t) +
                                             ": an observation holds a NaN or infinity (copy " +
                                             std::to_string(first_bad_row(obs)) + ")");
      buffer_.store_observations(t, obs);
      buffer_.fill_step_windows(t, *windows_);
      const auto act_start = Clock::now();
      actor_.forward(windows_->view());
      for (Index q = 0; q < local_shards_; ++q)
        actor_.sample(rngs_[std::size_t(q)], false, buffer_.actions_at(t),
                      std::span<double>(buffer_.log_probs.row(t).data(), std::size_t(N)),
                      q * copies_per_shard_, (q + 1) * copies_per_shard_);
      acting += Clock::now() - act_start;
      buffer_.means_at(t) = actor_.mean();
      const auto ls = actor_.log_std();
      if (ls.rows() == 1)
        buffer_.log_stds_at(t) = ls.replicate(N, 1);
      else
        buffer_.log_stds_at(t) = ls;
      buffer_.values.row(t) = actor_.value().transpose().template cast<double>();
      env_actions_ = buffer_.actions_at(t).template cast<double>();
      if (!env_actions_.allFinite())
        throw ValueError(where() + ", step " + std::to_string(t) +
                         ": the policy's action is NaN or infinite (copy " +
                         std::to_string(first_bad_row(env_actions_)) + ")");
      clip_to_bounds(m, env_actions_);
      buffer_.store_executed_actions(t, env_actions_);
      const auto step_start = Clock::now();
      env_.step(env_actions_);
      stepping += Clock::now() - step_start;
      const Eigen::VectorXd& r = env_.rewards();
      for (Index i = 0; i < N; ++i) {
        if (!std::isfinite(r[i]))
          throw ValueError(where() + ", step " + std::to_string(t) + ": copy " +
                           std::to_string(i) + " returned reward " + std::to_string(r[i]));
        buffer_.rewards(t, i) = r[i];
        const bool terminated = env_.terminated(i), truncated = env_.truncated(i);
        if (terminated)  // both set: the task ended, nothing to bootstrap
          buffer_.record_termination(t, i);
        else if (truncated)
          buffer_.record_truncation(t, i, env_.final_observation(i).flat.transpose());
        if (terminated || truncated) {
          if (comm_.size() == 1) recent_.add(env_.episode(i));  // else: every rank's, in order, below
          finished_.push_back({timesteps_ + long((t + 1) * N) * comm_.size(), first_copy_ + i, env_.episode(i).episode_return,
                               long(env_.episode(i).length)});
        }
      }
    }
    timesteps_ += long(T * N) * comm_.size();  // the run's steps: every rank's
    // Bootstrap values: the observation after the last step, then every truncation, N at a time
    // (rows past `count` keep older windows, whose values are not read).
    const auto bootstrap_start = Clock::now();  // acting too: the value forwards
    for (Index i = 0; i < N; ++i)
      buffer_.fill_next_window(i, env_.flat_observations().row(i), *windows_, i);
    actor_.forward(windows_->view());
    buffer_.last_values = actor_.value().template cast<double>();
    for (Index begin = 0; begin < buffer_.truncations(); begin += N) {
      const Index count = std::min(N, buffer_.truncations() - begin);
      for (Index k = 0; k < count; ++k) buffer_.fill_truncated_window(begin + k, *windows_, k);
      actor_.forward(windows_->view());
      const auto v = actor_.value();
      for (Index k = 0; k < count; ++k) buffer_.set_final_value(begin + k, double(v(k, 0)));
    }
    acting += Clock::now() - bootstrap_start;
    stats_.env_seconds = std::chrono::duration<double>(stepping).count();
    stats_.acting_seconds = std::chrono::duration<double>(acting).count();
    if (!buffer_.final_values.allFinite() || !buffer_.last_values.allFinite() ||
        !buffer_.values.allFinite())
      throw ValueError(where() + ": the value head returned a NaN or infinity");
    buffer_.compute_advantages(config_.gamma, config_.lambda);
    if (comm_.size() > 1) gather_episodes();
    recent_.summarize(stats_);
  }

  // Every rank's finished episodes on every rank, in the order one process would have met them
  // (by step, then by global copy), so the episode statistics and logs are the whole job's. Two
  // sums: the counts, then each rank's rows at its offset in a buffer that only grows.
  void gather_episodes() {
    const int R = comm_.size(), me = comm_.rank();
    counts_.assign(std::size_t(R), 0.0);
    counts_[std::size_t(me)] = double(finished_.size());
    comm_.sum(std::span<double>(counts_));
    std::size_t total = 0, offset = 0;
    for (int r = 0; r < R; ++r) {
      if (r == me) offset = total;
      total += std::size_t(counts_[std::size_t(r)]);
    }
    if (episode_rows_.size() < 4 * total) episode_rows_.resize(4 * total);
    std::fill_n(episode_rows_.begin(), 4 * total, 0.0);
    for (std::size_t k = 0; k < finished_.size(); ++k) {
      double* row = episode_rows_.data() + 4 * (offset + k);
      row[0] = double(finished_[k].timesteps), row[1] = double(finished_[k].copy);
      row[2] = finished_[k].episode_return, row[3] = double(finished_[k].length);
    }
    comm_.sum(std::span<double>(episode_rows_.data(), 4 * total));
    finished_.clear();
    for (std::size_t k = 0; k < total; ++k) {
      const double* row = episode_rows_.data() + 4 * k;
      finished_.push_back({long(row[0]), Index(row[1]), row[2], long(row[3])});
    }
    std::sort(finished_.begin(), finished_.end(), [](const FinishedEpisode& a, const FinishedEpisode& b) {
      return a.timesteps != b.timesteps ? a.timesteps < b.timesteps : a.copy < b.copy;
    });
    for (const FinishedEpisode& e : finished_) recent_.add({e.episode_return, Index(e.length)});
  }

  static Index first_bad_row(const RowMatrix<double>& m) {
    for (Index i = 0; i < m.rows(); ++i)
      if (!m.row(i).allFinite()) return i;
    return -1;
  }

  void update() {
    const double lr = current_lr();
    optimizer_.set_lr(lr);
    const Index N = env_.size(), T = buffer_.steps();
    double pg = 0, vl = 0, ent = 0, kl = 0, akl = 0, cf = 0, aux = 0;
    long minibatches = 0;
    int epochs_run = 0;
    bool stop = false;
    for (int epoch = 0; epoch < config_.epochs && !stop; ++epoch) {
      for (Index q = 0; q < local_shards_; ++q) {  // the shard's samples, step-major, shuffled
        std::vector<Index>& order = orders_[std::size_t(q)];
        Index at = 0;
        for (Index t = 0; t < T; ++t)
          for (Index i = q * copies_per_shard_; i < (q + 1) * copies_per_shard_; ++i) order[std::size_t(at++)] = t * N + i;
        std::shuffle(order.begin(), order.end(), rngs_[std::size_t(q)]);
      }
      ++epochs_run;
      Index mb = 0;
      for (Index begin = 0; begin < shard_samples_; begin += shard_minibatch_, ++mb) {
        const Index share = std::min(shard_minibatch_, shard_samples_ - begin);
        Minibatch& L = share == shard_minibatch_ ? *full_ : *tail_;
        for (Index q = 0; q < local_shards_; ++q)
          std::copy_n(orders_[std::size_t(q)].begin() + std::ptrdiff_t(begin), share,
                      rows_.begin() + std::ptrdiff_t(q * share));
        L.gather(policy_, buffer_, std::span<const Index>(rows_), false);
        if (config_.normalize_advantage) L.normalize_advantages(comm_, share * config_.shards);
        L.graph.forward();
        const PpoLoss<S>& loss = L.loss;
        double m[kLossValues] = {double(L.objective.value()(0, 0)), double(loss.surrogate.value()(0, 0)),
                                 double(loss.value_loss.value()(0, 0)), double(loss.entropy.value()(0, 0)),
                                 loss.kl.valid() ? double(loss.kl.value()(0, 0)) : 0.0, loss.approx_kl(),
                                 loss.clip_fraction(config_.loss.clip),
                                 L.auxiliary.valid() ? double(L.auxiliary.value()(0, 0)) : 0.0};
        const bool parallel = comm_.size() > 1;
        if (parallel) {
          // The global minibatch's means: each rank's share is equal, so the mean of the ranks'.
          // They travel with the gradient in its one collective, so the backward comes first;
          // a minibatch the KL stop then refuses is computed and not applied (SB3 applies none).
          L.graph.backward(L.objective);
          const std::span<S> extra = gradients_.extra();
          for (int k = 0; k < kLossValues; ++k) extra[std::size_t(k)] = S(m[k]);
          gradients_.average();
          for (int k = 0; k < kLossValues; ++k) m[k] = double(extra[std::size_t(k)]) / double(comm_.size());
        }
        const double total = m[0], approx_kl = m[5];
        if (!std::isfinite(total)) {
          std::ostringstream os;
          os << where() << ", epoch " << epoch + 1 << ", minibatch " << mb + 1
             << ": the loss is " << total << " (surrogate " << m[1] << ", value loss " << m[2]
             << ", entropy " << m[3];
          if (L.auxiliary.valid()) os << ", auxiliary loss " << m[7];
          os << ")";
          throw ValueError(os.str());
        }
        if (config_.target_kl > 0 && approx_kl > 1.5 * config_.target_kl) {
          stop = true;  // SB3: this minibatch is not applied
          break;
        }
        if (!parallel) L.graph.backward(L.objective);
        for (const auto& p : params_)
          if (!p.frozen() &&
              !Eigen::Map<const Eigen::Array<S, Eigen::Dynamic, 1>>(p.slot->grad, p.size())
                   .allFinite())
            throw ValueError(where() + ", epoch " + std::to_string(epoch + 1) + ", minibatch " +
                             std::to_string(mb + 1) + ": the gradient of parameter '" + p.name +
                             "' holds a NaN or infinity (loss " + std::to_string(total) + ")");
        if (config_.max_grad_norm > 0) optim::clip_grad_norm(params_, config_.max_grad_norm);
        optimizer_.step();
        ++minibatches;
        pg += -m[1];
        vl += m[2];
        ent += -m[3];
        kl += m[4];
        akl += approx_kl;
        cf += m[6];
        aux += m[7];
        stats_.loss = total;
      }
    }
    n_updates_ += epochs_run;  // SB3's train/n_updates counts epochs, not minibatches
    check_parameters("after the update");
    const double n = double(std::max<long>(minibatches, 1));
    stats_.policy_gradient_loss = pg / n;
    stats_.value_loss = vl / n;
    stats_.entropy_loss = ent / n;
    stats_.kl_penalty = kl / n;
    stats_.approx_kl = akl / n;
    stats_.clip_fraction = cf / n;
    stats_.auxiliary_loss = full_->auxiliary.valid() ? aux / n : std::numeric_limits<double>::quiet_NaN();
    stats_.learning_rate = lr;
    stats_.clip_range = config_.loss.clip;
    stats_.n_updates = n_updates_;
    stats_.epochs_run = epochs_run;
    stats_.explained_variance = explained_variance();
    const auto ls = actor_.log_std();
    stats_.std = double(ls.template cast<double>().array().exp().mean());
  }

  double current_lr() const {
    if (config_.cosine_lr) {  // MetaMorph's get_iter_lr, iterations counted from 0
      const double it = double(iteration_ - 1), total = double(planned_iterations_);
      double lr = 0.5 * config_.lr * (1 + std::cos(std::numbers::pi * std::min(it / total, 1.0)));
      if (it < config_.warmup_iterations) {
        const double a = it / double(config_.warmup_iterations);
        lr *= config_.warmup_factor * (1 - a) + a;
      }
      return lr;
    }
    if (!config_.anneal_lr) return config_.lr;
    const double frac = 1.0 - double(iteration_ - 1) / double(planned_iterations_);
    return config_.lr * std::max(frac, 0.0);
  }

  // 1 - Var(returns - values) / Var(returns) over the rollout (SB3's explained_variance).
  double explained_variance() {
    const Index n = buffer_.samples();
    const auto ret = Eigen::Map<const Eigen::ArrayXd>(buffer_.returns.data(), n);
    const auto val = Eigen::Map<const Eigen::ArrayXd>(buffer_.values.data(), n);
    const double var_ret = (ret - ret.mean()).square().mean();
    residuals_ = ret - val;
    const double var_diff = (residuals_.array() - residuals_.mean()).square().mean();
    return var_ret == 0 ? std::numeric_limits<double>::quiet_NaN() : 1.0 - var_diff / var_ret;
  }

  Env& env_;
  P& policy_;
  PpoConfig config_;
  std::uint64_t seed_;
  dist::Communicator& comm_;
  Index local_shards_, first_shard_, first_copy_;  // this rank's shards and first global copy
  Index copies_per_shard_ = 0, shard_samples_ = 0, shard_minibatch_ = 0;
  std::vector<std::mt19937_64> rngs_;             // one per local shard: actions and shuffling
  GaussianActor<P> actor_;
  RolloutBuffer<S> buffer_;
  std::vector<nn::NamedParam<S>> params_;
  optim::AdamW<S> optimizer_;
  dist::GradientAllreduce<S> gradients_;
  std::unique_ptr<Minibatch> full_, tail_;
  std::vector<std::vector<Index>> orders_;  // per local shard: its samples, shuffled each epoch
  std::vector<Index> rows_;                 // one minibatch's rows: every shard's share
  std::vector<double> counts_, episode_rows_;  // gather_episodes()' buffers
  RowMatrix<double> env_actions_;
  std::unique_ptr<ObservationWindow<S>> windows_;  // the N copies' windows for acting
  Eigen::VectorXd residuals_;
  RecentEpisodes recent_;
  std::vector<FinishedEpisode> finished_;
  long iteration_ = 0, timesteps_ = 0, timesteps_at_start_ = 0, n_updates_ = 0;
  long planned_iterations_ = 0;
  bool started_ = false;
  std::chrono::steady_clock::time_point start_time_;
  IterationStats stats_;
};

}  // namespace odm::rl
