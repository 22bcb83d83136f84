// Pretrainer: the pretraining loop of the paper's Algorithm 1 over one ODM model.
//
//   pretrain::Pretrainer<float> trainer(model, sources, curriculum, config);
//   while (!trainer.finished()) { auto r = trainer.step(); ... }
//   auto scores = trainer.validate();          // held-out MSE per dataset
//   trainer.save_state(w) / load_state(r)      // with the model and optimizer: an exact resume
//
// Each batch: the curriculum names a dataset; its sampler draws B windows; the network of that
// dataset's body (one graph per body, built on first use: the backbone and that body's family
// modules only) is fed them; L = eta_i MSE(a-hat, a) + eta_p MSE(s-hat, s) (pretrain_loss.hpp);
// backward; gradients clipped to a global norm; AdamW. Freezing needs no flags: a graph holds
// only the active family's modules, so no other family's parameter is touched by backward, and
// AdamW skips untouched parameters entirely (value, moments, step count; docs/design/0040), so
// every other body's tensors and Adam state stay bit-equal while the backbone always trains.
//
// Data parallel (docs/design/0064, 0048): with `shards` > 1 a batch of B windows is split into
// shards of B / shards windows, each drawn from its own sampler streams, whose gradients are
// averaged (one collective per batch, dist::GradientAllreduce); the ranks of a communicator share
// the shards out, so `mpirun -np R` with R shards gives the bits of one process with R shards.
// Every rank draws the same datasets (the mixing engine is replicated) and holds every parameter.
//
// Observations are normalised with one set of statistics per body, pooled over its pioneers'
// training episodes (the held-out episodes are normalised with the same numbers), so every
// pioneer of a body speaks the same units and the pretrained policy can act through one
// observation normaliser (body_statistics()). A non-finite loss or gradient stops the step
// before the optimizer moves, with an error naming the tensor, the batch and the dataset.
#pragma once

#include <cmath>
#include <limits>
#include <map>
#include <optional>
#include <memory>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include "odm/data/dataset.hpp"
#include "odm/data/window_sampler.hpp"
#include "odm/dist/communicator.hpp"
#include "odm/dist/gradient_allreduce.hpp"
#include "odm/io/state_stream.hpp"
#include "odm/model/odm_model.hpp"
#include "odm/optim/adam.hpp"
#include "odm/optim/clip.hpp"
#include "odm/optim/schedule.hpp"
#include "odm/pretrain/curriculum.hpp"
#include "odm/pretrain/pretrain_loss.hpp"

namespace odm::pretrain {

// One pioneer's data for one body.
struct PretrainSource {
  std::string family;     // the model's modules it trains (bodies.<family>.*)
  std::string level;      // "expert", "medium", ...
  std::string label;      // for logs: where it came from
  data::Dataset train;    // finished (validated, statistics)
  data::Dataset validation;  // held-out episodes; may be empty (no validation for it)
};

enum class ScheduleKind { constant, cosine };

struct OptimizerSettings {
  double lr = 3e-4;
  ScheduleKind schedule = ScheduleKind::cosine;
  long warmup = 100;          // batches of linear warm-up (cosine)
  double min_lr = 3e-5;       // the cosine's floor
  double weight_decay = 0.01; // the paper's "Adam with weight decay 0.01" (AdamW)
  double clip_norm = 1.0;     // global gradient norm; 0 = no clipping
};

struct PretrainerConfig {
  LossWeights loss;
  OptimizerSettings optim;
  std::uint64_t seed = 0;
  Index validation_batches = 4;  // batches of held-out windows per dataset and validation
  // Micro-batches of B / shards windows a batch is split into (each with its own sampler
  // streams); a data-parallel job's ranks take shards / ranks each. 1: one batch of B, as before.
  Index shards = 1;
};

struct StepResult {
  long batch = 0;        // index of the batch just trained
  Index stage = 0, dataset = 0;
  double loss = 0, imitation = 0, prediction = 0, grad_norm = 0, lr = 0;
};

struct ValidationScore {
  double action_mse = std::numeric_limits<double>::quiet_NaN();
  double state_mse = std::numeric_limits<double>::quiet_NaN();
};

// A non-finite loss or gradient: the run stops, keeping its last good checkpoint.
struct NonFiniteError : ValueError {
  using ValueError::ValueError;
};

template <class S>
class Pretrainer {
 public:
  // The model and sources must outlive the trainer; sources are not resized after this.
  // With a communicator of R ranks (same model, sources and config on each), rank r trains shards
  // [r shards / R, (r + 1) shards / R) of every batch.
  Pretrainer(model::OdmModel<S>& model, std::vector<PretrainSource>& sources, Curriculum curriculum,
             PretrainerConfig config, dist::Communicator& comm = dist::single_process())
      : model_(&model), sources_(&sources), plan_(std::move(curriculum)), config_(config),
        optimizer_(nn::parameters<S>(model), {.lr = config.optim.lr, .weight_decay = config.optim.weight_decay}),
        rng_(config.seed ^ 0x9E3779B97F4A7C15ull), comm_(&comm) {
    const std::string op = "odm::pretrain::Pretrainer";
    config_.loss.validate();
    if (!(config_.optim.lr > 0) || !(config_.optim.min_lr >= 0) || config_.optim.warmup < 0 ||
        !(config_.optim.clip_norm >= 0))
      throw ValueError(op + ": lr must be > 0, min_lr >= 0, warmup >= 0, clip_norm >= 0");
    if (config_.validation_batches < 1)
      throw ValueError(op + ": validation_batches " + std::to_string(config_.validation_batches) + ", allowed >= 1");
    if (sources.empty()) throw ValueError(op + ": no datasets");
    const Index B = plan_.spec().batch, R = comm.size();
    if (config_.shards < 1 || B % config_.shards != 0 || config_.shards % R != 0)
      throw ValueError(op + ": shards " + std::to_string(config_.shards) + " must divide the batch (" +
                       std::to_string(B) + " windows) and be a multiple of the ranks (" + std::to_string(R) + ")");
    local_shards_ = config_.shards / R;
    first_shard_ = comm.rank() * local_shards_;
    const Index T = model.window();
    for (std::size_t d = 0; d < sources.size(); ++d) {
      const PretrainSource& s = sources[d];
      const std::string name = "dataset " + std::to_string(d) + " ('" + s.label + "', body '" + s.train.body.name + "')";
      const model::BodyFamily& f = model.body(s.family).family;  // unknown family: named there
      const env::Morphology& b = s.train.body;
      if (b.joints != f.joints || b.obs_per_joint != f.obs_per_joint || b.act_per_joint != f.act_per_joint ||
          b.extero != f.extero)
        throw ValueError(op + ": " + name + " has K, n, m, x = " + dims(b.joints, b.obs_per_joint, b.act_per_joint, b.extero) +
                         "; the model's family '" + f.name + "' is " + dims(f.joints, f.obs_per_joint, f.act_per_joint, f.extero));
      if (s.train.steps() == 0 || s.train.statistics.obs_mean.size() != b.flat_obs_size())
        throw ValueError(op + ": " + name + " has no training steps or no statistics (Dataset::finish)");
      for (std::size_t e = 0; e < d; ++e) {
        const env::Morphology& o = sources[e].train.body;
        if (o.name == b.name && (o.obs_mask != b.obs_mask || o.act_mask != b.act_mask ||
                                 o.flat_obs_size() != b.flat_obs_size() || sources[e].family != s.family))
          throw ValueError(op + ": " + name + " and dataset " + std::to_string(e) +
                           " name the same body with different layouts or families");
      }
    }
    for (const auto& st : plan_.stages())
      for (const auto& p : st.pioneers) {
        if (p.dataset < 0 || p.dataset >= Index(sources.size()))
          throw ValueError(op + ": the curriculum names dataset " + std::to_string(p.dataset) + " of " +
                           std::to_string(sources.size()));
        if (!plan_.mixed() && sources[std::size_t(p.dataset)].family != st.family)
          throw ValueError(op + ": stage '" + st.family + "' lists dataset " + std::to_string(p.dataset) +
                           " of family '" + sources[std::size_t(p.dataset)].family + "'");
      }
    pool_statistics();
    // Shard k of dataset d has its own stream; shard 0's is the one an unsharded run has.
    for (std::size_t d = 0; d < sources.size(); ++d) {
      data::WindowSamplerConfig sc{.batch = B / config_.shards, .window = T, .return_scale = 1.0,
                                   .normalize_observations = true, .seed = 0};
      for (Index j = 0; j < local_shards_; ++j) {
        sc.seed = config.seed * 1000003 + d + std::uint64_t(first_shard_ + j) * kShardStride;
        samplers_.emplace_back(sources[d].train, sc);
      }
      if (sources[d].validation.steps() > 0) {
        sc.seed = validation_seed(d, first_shard_);
        validators_.emplace_back(std::make_unique<data::WindowSampler>(sources[d].validation, sc));
      } else {
        validators_.emplace_back(nullptr);
      }
    }
    if (config_.shards > 1) {  // the losses ride in the gradient collective
      allreduce_.emplace(nn::parameters<S>(model), comm, 3);
      allreduce_->broadcast_parameters();
    }
    const long total = plan_.total_batches();
    if (config_.optim.schedule == ScheduleKind::cosine) {
      const long warmup = std::min(config_.optim.warmup, total / 10);
      cosine_ = optim::CosineWithWarmup{config_.optim.lr, warmup, std::max(total, warmup + 1),
                                        std::min(config_.optim.min_lr, config_.optim.lr), 0.0};
    }
  }

  bool finished() const { return batch_ >= plan_.total_batches(); }
  long batches_done() const { return batch_; }
  // Bytes each gradient collective carries (0 without shards: nothing is reduced).
  std::size_t allreduce_bytes() const { return allreduce_ ? allreduce_->bytes() : 0; }
  long samples_done() const { return batch_ * plan_.spec().batch; }
  const Curriculum& curriculum() const { return plan_; }
  Index current_stage() const { return plan_.stage_of(std::min(batch_, plan_.total_batches() - 1)); }
  optim::AdamW<S>& optimizer() { return optimizer_; }
  const PretrainerConfig& config() const { return config_; }
  double lr_at(long b) const { return cosine_ ? (*cosine_)(b) : config_.optim.lr; }

  // The pooled observation statistics of a body (mean, std per flat entry; std 0 -> unscaled).
  const data::Statistics& body_statistics(const std::string& body) const {
    const auto it = statistics_.find(body);
    if (it == statistics_.end()) throw ValueError("odm::pretrain::Pretrainer: no dataset of body '" + body + "'");
    return it->second;
  }

  // One batch: forward, backward, clip, AdamW. Throws NonFiniteError before the optimizer moves.
  StepResult step() {
    if (finished()) throw UsageError("odm::pretrain::Pretrainer::step: the curriculum is done");
    StepResult r;
    r.batch = batch_;
    r.stage = plan_.stage_of(batch_);
    r.dataset = plan_.dataset_for(batch_, rng_);
    BodyGraph& bg = graph_for(r.dataset);
    r.lr = lr_at(batch_);
    optimizer_.set_lr(r.lr);
    if (allreduce_) allreduce_->clear();
    S sums[3] = {S(0), S(0), S(0)};  // loss, imitation, prediction over this rank's shards
    for (Index j = 0; j < local_shards_; ++j) {
      load(bg, samplers_[std::size_t(r.dataset * local_shards_ + j)].sample());
      bg.g.forward();
      r.loss = double(bg.loss.total.value()(0, 0));
      r.imitation = double(bg.loss.imitation.value()(0, 0));
      r.prediction = double(bg.loss.prediction.value()(0, 0));
      if (!std::isfinite(r.loss))
        throw NonFiniteError(where(r) + (config_.shards > 1 ? " shard " + std::to_string(first_shard_ + j) : "") +
                             ": the loss is " + std::to_string(r.loss) + " (imitation " + std::to_string(r.imitation) +
                             ", prediction " + std::to_string(r.prediction) + ")" + first_non_finite_parameter());
      bg.g.backward(bg.loss.total);
      if (allreduce_) {
        allreduce_->accumulate();
        sums[0] += bg.loss.total.value()(0, 0), sums[1] += bg.loss.imitation.value()(0, 0);
        sums[2] += bg.loss.prediction.value()(0, 0);
      }
    }
    if (allreduce_) {  // the mean over every shard of every rank
      std::copy(sums, sums + 3, allreduce_->extra().begin());
      allreduce_->reduce_mean(int(config_.shards));
      const auto e = allreduce_->extra();
      const double n = double(config_.shards);
      r.loss = double(e[0]) / n, r.imitation = double(e[1]) / n, r.prediction = double(e[2]) / n;
    }
    r.grad_norm = config_.optim.clip_norm > 0 ? optim::clip_grad_norm(optimizer_.params(), config_.optim.clip_norm)
                                              : optim::clip_grad_norm(optimizer_.params(), 1e300);
    if (!std::isfinite(r.grad_norm)) {
      for (const auto& p : optimizer_.params())
        if (p.touched())
          for (Index i = 0; i < p.size(); ++i)
            if (!std::isfinite(double(p.slot->grad[i])))
              throw NonFiniteError(where(r) + ": the gradient of '" + p.name + "' is " +
                                   std::to_string(double(p.slot->grad[i])) + " at entry " + std::to_string(i));
      throw NonFiniteError(where(r) + ": the gradient norm is " + std::to_string(r.grad_norm));
    }
    optimizer_.step();
    ++batch_;
    if (!plan_.mixed() && plan_.ends_stage(r.batch)) release_graphs_except(r.dataset);
    return r;
  }

  // Held-out MSE of every dataset with validation episodes (NaN scores for one without): the same
  // validation_batches x B windows each time (its sampler restarts from a fixed seed), weighted
  // by kept cells. Forward only: no parameter or optimizer state changes.
  std::vector<ValidationScore> validate() {
    // Per dataset: kept-cell-weighted sums of both MSEs and the cells, summed over the shards
    // (shard by shard from 0, then over the ranks in rank order: the same bits for any split).
    std::vector<double> sums(4 * sources_->size(), 0.0);
    for (std::size_t d = 0; d < sources_->size(); ++d) {
      if (!validators_[d]) continue;
      data::WindowSampler& v = *validators_[d];
      BodyGraph& bg = graph_for(Index(d));
      for (Index j = 0; j < local_shards_; ++j) {
        v.reseed(validation_seed(d, first_shard_ + j));
        double sa = 0, ss = 0, na = 0, ns = 0;
        for (Index i = 0; i < config_.validation_batches; ++i) {
          load(bg, v.sample());
          bg.g.forward();
          const double ka = double(bg.loss.kept_actions().values().count());
          const double ks = double(bg.loss.kept_states().values().count());
          sa += ka * double(bg.loss.imitation.value()(0, 0)), na += ka;
          ss += ks * double(bg.loss.prediction.value()(0, 0)), ns += ks;
        }
        double* out = sums.data() + 4 * d;
        out[0] += sa, out[1] += na, out[2] += ss, out[3] += ns;
      }
    }
    if (comm_->size() > 1) comm_->sum(std::span<double>(sums));
    std::vector<ValidationScore> out(sources_->size());
    for (std::size_t d = 0; d < sources_->size(); ++d) {
      if (!validators_[d]) continue;
      const double* x = sums.data() + 4 * d;
      out[d] = {x[1] > 0 ? x[0] / x[1] : std::numeric_limits<double>::quiet_NaN(),
                x[3] > 0 ? x[2] / x[3] : std::numeric_limits<double>::quiet_NaN()};
    }
    if (!plan_.mixed()) {
      const Index stage = current_stage();
      release_graphs_except(plan_.stages()[std::size_t(stage)].pioneers.front().dataset);
    }
    return out;
  }

  // The run's position: batches done, the mixed draw's engine, every training sampler's engine.
  // With the model's tensors and the optimizer's state (io::save_checkpoint) that is all a run is.
  void save_state(io::StateWriter& w) const {
    w.u64("pretrain.batch", std::uint64_t(batch_));
    w.u64("pretrain.datasets", sources_->size());
    w.engine("pretrain.rng", rng_);
    for (std::size_t d = 0; d < sources_->size(); ++d)
      for (Index j = 0; j < local_shards_; ++j)
        samplers_[d * std::size_t(local_shards_) + std::size_t(j)].save_state(w, sampler_key(d, first_shard_ + j));
  }
  void load_state(io::StateReader& r) {
    const std::uint64_t b = r.u64("pretrain.batch");
    if (b > std::uint64_t(plan_.total_batches()))
      throw ValueError("odm::pretrain::Pretrainer::load_state: batch " + std::to_string(b) +
                       " is past this curriculum's " + std::to_string(plan_.total_batches()));
    const std::uint64_t n = r.u64("pretrain.datasets");
    if (n != sources_->size())
      throw ValueError("odm::pretrain::Pretrainer::load_state: the run had " + std::to_string(n) +
                       " datasets, this one has " + std::to_string(sources_->size()));
    r.engine("pretrain.rng", rng_);
    for (std::size_t d = 0; d < sources_->size(); ++d)
      for (Index j = 0; j < local_shards_; ++j)
        samplers_[d * std::size_t(local_shards_) + std::size_t(j)].load_state(r, sampler_key(d, first_shard_ + j));
    batch_ = long(b);
  }

 private:
  // One body's network and loss for B windows, with its staging buffers. Targets and inputs share
  // the observation grid: (B T) x K n is the same memory as (B T K) x n.
  struct BodyGraph {
    ad::Graph<S> g;
    model::OdmNetwork<S> net;
    PretrainLoss<S> loss;
    RowMatrix<S> observations, exteroception, previous_actions, actions;
    RowMatrix<bool> valid;
    RowMatrix<Index> timesteps;
    BodyGraph(const model::OdmModel<S>& m, const PretrainSource& s, Index B, Index T, const LossWeights& w)
        : net(m.build(g, s.family, s.train.body, B, T, model::HeadRows::all_steps)),
          loss(g, net, m.config().layout, w) {
      const env::Morphology& b = s.train.body;
      observations.setZero(B * T * b.joints, b.obs_per_joint);
      exteroception.setZero(B * T, b.extero);
      previous_actions.setZero(B * T * b.joints, b.act_per_joint);
      actions.setZero(B * T, b.joints * b.act_per_joint);
      valid.setConstant(B, T, false);
      timesteps.setZero(B, T);
    }
  };

  static std::string dims(Index K, Index n, Index m, Index x) {
    return std::to_string(K) + ", " + std::to_string(n) + ", " + std::to_string(m) + ", " + std::to_string(x);
  }
  static constexpr std::uint64_t kShardStride = 0x5851F42D4C957F2Dull;  // shard k's seeds: + k * this
  std::uint64_t validation_seed(std::size_t d, Index shard) const {
    return config_.seed * 7919 + 104729 + d + std::uint64_t(shard) * kShardStride;
  }
  static std::string sampler_key(std::size_t d, Index shard) {  // shard 0's: an unsharded run's key
    return "pretrain.sampler." + std::to_string(d) + (shard == 0 ? "" : ".shard" + std::to_string(shard));
  }
  std::string where(const StepResult& r) const {
    const PretrainSource& s = (*sources_)[std::size_t(r.dataset)];
    return "batch " + std::to_string(r.batch) + " (stage '" + plan_.stages()[std::size_t(r.stage)].family +
           "', dataset '" + s.label + "')";
  }
  std::string first_non_finite_parameter() const {
    for (const auto& p : optimizer_.params())
      for (Index i = 0; i < p.size(); ++i)
        if (!std::isfinite(double(p.slot->value[i])))
          return "; parameter '" + p.name + "' holds " + std::to_string(double(p.slot->value[i])) +
                 " at entry " + std::to_string(i);
    return "";
  }

  // Pooled mean and std per body over its pioneers' training steps (the parallel-variance rule).
  void pool_statistics() {
    std::map<std::string, std::pair<Eigen::VectorXd, Eigen::VectorXd>> sums;  // sum x, sum x^2
    std::map<std::string, double> counts;
    for (const auto& s : *sources_) {
      const auto& st = s.train.statistics;
      const double n = double(s.train.steps());
      auto& [sx, sxx] = sums[s.train.body.name];
      if (sx.size() == 0) sx = Eigen::VectorXd::Zero(st.obs_mean.size()), sxx = sx;
      sx += n * st.obs_mean;
      sxx += n * (st.obs_std.array().square() + st.obs_mean.array().square()).matrix();
      counts[s.train.body.name] += n;
    }
    for (const auto& [body, sum] : sums) {
      const double n = counts[body];
      data::Statistics st;
      st.obs_mean = sum.first / n;
      st.obs_std = (sum.second / n - st.obs_mean.cwiseProduct(st.obs_mean)).cwiseMax(0.0).cwiseSqrt();
      // Entries constant in every pioneer stay exactly 0 (unscaled), not a rounding residue.
      for (Index j = 0; j < st.obs_std.size(); ++j)
        if (st.obs_std[j] < 1e-12 * std::max(1.0, std::abs(st.obs_mean[j]))) st.obs_std[j] = 0;
      statistics_[body] = st;
    }
    for (auto& s : *sources_) {
      const auto& st = statistics_[s.train.body.name];
      for (data::Dataset* d : {&s.train, &s.validation}) {
        if (d->steps() == 0) continue;
        d->statistics.obs_mean = st.obs_mean;
        d->statistics.obs_std = st.obs_std;
      }
    }
  }

  BodyGraph& graph_for(Index d) {
    const PretrainSource& s = (*sources_)[std::size_t(d)];
    auto& slot = graphs_[s.train.body.name];
    if (!slot)
      slot = std::make_unique<BodyGraph>(*model_, s, plan_.spec().batch / config_.shards, model_->window(), config_.loss);
    return *slot;
  }
  // Between stages the previous stage's graphs are dropped (a Unimal curriculum has many bodies).
  void release_graphs_except(Index keep_dataset) {
    const std::string keep = (*sources_)[std::size_t(keep_dataset)].train.body.name;
    const PlannedStage& now = plan_.stages()[std::size_t(current_stage())];
    for (auto it = graphs_.begin(); it != graphs_.end();) {
      bool needed = it->first == keep;
      for (const auto& p : now.pioneers) needed |= (*sources_)[std::size_t(p.dataset)].train.body.name == it->first;
      it = needed ? std::next(it) : graphs_.erase(it);
    }
  }

  // A sampler batch into the body's network and loss.
  void load(BodyGraph& bg, const data::WindowBatch& wb) {
    const Index B = bg.net.batch, T = bg.net.window;
    const env::Morphology& mo = *bg.net.morphology;
    const Index K = mo.joints, n = mo.obs_per_joint, m = mo.act_per_joint;
    // The grids: obs_grid (B T) x K n is observations (B T K) x n in the same row-major order.
    Eigen::Map<RowMatrix<S>>(bg.observations.data(), B * T, K * n) = wb.obs_grid.leftCols(K * n).template cast<S>();
    bg.exteroception = wb.extero.template cast<S>();
    bg.actions = wb.act_grid.leftCols(K * m).template cast<S>();
    Eigen::Map<RowMatrix<S>> prev(bg.previous_actions.data(), B * T, K * m);
    const bool from_window = model_->config().timestep_origin == model::TimestepOrigin::window;
    for (Index b = 0; b < B; ++b) {
      prev.row(b * T).setZero();
      for (Index h = 1; h < T; ++h) prev.row(b * T + h) = bg.actions.row(b * T + h - 1);
      // The model's timestep origin (model/config.hpp), as acting reads it too.
      Index since_start = 0;
      for (Index h = 0; h < T; ++h) {
        bg.valid(b, h) = wb.mask(b, h);
        bg.timesteps(b, h) = !wb.mask(b, h) ? 0 : from_window ? since_start++ : Index(wb.timesteps(b, h));
      }
    }
    model_->set_inputs(bg.net, {bg.observations, bg.exteroception, bg.previous_actions, bg.valid, bg.timesteps});
    bg.loss.set_targets(bg.net, {bg.actions, Eigen::Map<const RowMatrix<S>>(bg.observations.data(), B * T, K * n),
                                 bg.exteroception, bg.valid});
  }

  model::OdmModel<S>* model_;
  std::vector<PretrainSource>* sources_;
  Curriculum plan_;
  PretrainerConfig config_;
  optim::AdamW<S> optimizer_;
  std::optional<optim::CosineWithWarmup> cosine_;
  std::mt19937_64 rng_;
  dist::Communicator* comm_;
  Index local_shards_ = 1, first_shard_ = 0;
  std::optional<dist::GradientAllreduce<S>> allreduce_;  // shards > 1 only
  std::vector<data::WindowSampler> samplers_;  // dataset d's local shard j at d * local_shards_ + j
  std::vector<std::unique_ptr<data::WindowSampler>> validators_;
  std::map<std::string, std::unique_ptr<BodyGraph>> graphs_;
  std::map<std::string, data::Statistics> statistics_;
  long batch_ = 0;
};

}  // namespace odm::pretrain
