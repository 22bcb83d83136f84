// DtTrainer: the Decision Transformer's offline training loop over one dataset, as the DT code's
// gym experiment runs it (FACTS.md): batches of 64 windows of K steps, states normalised with the
// dataset's mean and std, returns-to-go scaled (1 / 1000), MSE of the tanh action head on the
// real steps, AdamW (lr 1e-4, weight decay 1e-4 on every parameter), linear warm-up over 10k
// updates (LambdaLR min((s + 1) / w, 1)), gradients clipped to a global norm of 0.25.
//
//   offline::DtTrainer<float> trainer(model, dataset, config);
//   for (...) { auto r = trainer.step(); ... }
//   trainer.save_state(w) / load_state(r)   // with the model and optimizer: an exact resume
//
// Windows come from data::WindowSampler: the K steps ending at a uniformly drawn step, padded on
// the left at the episode's start (the DT code draws a start and pads windows that run past the
// episode's end; docs/design/0070 says why the difference is small). Timesteps past the
// embedding's table use its last row, as the DT code clamps them. A non-finite loss or gradient
// stops the step before the optimizer moves. step() allocates nothing after the first call.
//
// Data parallel (docs/design/0064, as the pretrainer's shards, 0048): with `shards` > 1 a batch of
// B windows is split into shards of B / shards windows, each with its own sampler and dropout
// streams; their gradients accumulate shard by shard and are averaged in one collective
// (dist::GradientAllreduce), so `mpirun -np R` with R shards gives the bits of one process with
// R shards. Shard 0's streams are an unsharded run's, so shards = 1 is the plain trainer.
#pragma once

#include <algorithm>
#include <cmath>
#include <optional>
#include <string>
#include <vector>

#include "odm/data/dataset.hpp"
#include "odm/dist/gradient_allreduce.hpp"
#include "odm/data/window_sampler.hpp"
#include "odm/io/state_stream.hpp"
#include "odm/model/decision_transformer.hpp"
#include "odm/nn/dropout.hpp"
#include "odm/optim/adam.hpp"
#include "odm/optim/clip.hpp"
#include "odm/optim/schedule.hpp"

namespace odm::offline {

struct DtTrainerConfig {
  Index batch = 64;
  double lr = 1e-4;
  double weight_decay = 1e-4;
  long warmup = 10000;         // updates of linear warm-up
  double clip_norm = 0.25;     // global gradient norm; 0 = no clipping
  double return_scale = 1e-3;  // returns-to-go are multiplied by this
  std::uint64_t seed = 0;
  // Micro-batches of batch / shards windows with their own streams; a data-parallel job's ranks
  // take shards / ranks each. 1: one batch, as before.
  Index shards = 1;

  void validate() const {
    const std::string op = "odm::offline::DtTrainerConfig: ";
    if (batch <= 0) throw ValueError(op + "batch is " + std::to_string(batch) + ", must be positive");
    if (!(lr > 0) || !std::isfinite(lr)) throw ValueError(op + "lr is " + std::to_string(lr) + ", must be > 0");
    if (!(weight_decay >= 0)) throw ValueError(op + "weight_decay must be >= 0");
    if (warmup <= 0) throw ValueError(op + "warmup is " + std::to_string(warmup) + ", must be >= 1");
    if (!(clip_norm >= 0)) throw ValueError(op + "clip_norm must be >= 0");
    if (!(return_scale > 0) || !std::isfinite(return_scale))
      throw ValueError(op + "return_scale is " + std::to_string(return_scale) + ", must be positive and finite");
    if (shards < 1 || batch % shards != 0)
      throw ValueError(op + "shards " + std::to_string(shards) + " must divide the batch (" + std::to_string(batch) +
                       " windows)");
  }
};

struct DtStepResult {
  long step = 0;  // index of the update just made
  double loss = 0, grad_norm = 0, lr = 0;
};

// A non-finite loss or gradient: the run stops, keeping its last good checkpoint.
struct DtNonFiniteError : ValueError {
  using ValueError::ValueError;
};

template <class S>
class DtTrainer {
 public:
  // The model and dataset must outlive the trainer. The dataset must be finished (statistics)
  // and of the model's sizes. With a communicator of R ranks (the same model, dataset and config
  // on each; R divides shards), rank r trains shards [r shards / R, (r + 1) shards / R) of every
  // batch, and every rank starts from rank 0's parameters.
  DtTrainer(model::DecisionTransformer<S>& model, const data::Dataset& dataset, DtTrainerConfig config,
            dist::Communicator& comm = dist::single_process())
      : model_(&model),
        config_((config.validate(), config)),
        local_shards_(local_shard_count(config_, comm)),
        first_shard_(comm.rank() * local_shards_),
        graph_(model, config.batch / config.shards, model::DtGraphMode::training),
        optimizer_(nn::parameters<S>(model), {.lr = config.lr, .weight_decay = config.weight_decay}),
        schedule_{config.lr, config.warmup} {
    checked(dataset, model.config());
    samplers_.reserve(std::size_t(local_shards_));
    dropouts_.reserve(std::size_t(local_shards_));
    for (Index j = 0; j < local_shards_; ++j) {
      const std::uint64_t k = std::uint64_t(first_shard_ + j) * kShardStride;
      samplers_.emplace_back(dataset, data::WindowSamplerConfig{.batch = config.batch / config.shards,
                                                                .window = model.config().context,
                                                                .return_scale = config.return_scale,
                                                                .normalize_observations = true,
                                                                .seed = config.seed * 1000003 + 17 + k});
      dropouts_.emplace_back(model.config().dropout, config.seed * 7919 + 3 + k);
    }
    if (config_.shards > 1) {  // the loss rides in the gradient collective
      allreduce_.emplace(nn::parameters<S>(model), comm, 1);
      allreduce_->broadcast_parameters();
    }
  }

  long steps_done() const { return step_; }
  const DtTrainerConfig& config() const { return config_; }
  optim::AdamW<S>& optimizer() { return optimizer_; }
  model::DtGraph<S>& graph() { return graph_; }
  double lr_at(long step) const { return schedule_(step); }

  DtStepResult step() {
    DtStepResult r;
    r.step = step_;
    r.lr = schedule_(step_);
    optimizer_.set_lr(r.lr);
    if (allreduce_) allreduce_->clear();
    S loss_sum = S(0);  // over this rank's shards
    for (Index j = 0; j < local_shards_; ++j) {
      load(samplers_[std::size_t(j)].sample());
      for (const auto& m : graph_.dropout_masks) dropouts_[std::size_t(j)].sample(m);
      graph_.g.forward();
      r.loss = double(graph_.loss->value()(0, 0));
      if (!std::isfinite(r.loss))
        throw DtNonFiniteError(where() + (config_.shards > 1 ? " shard " + std::to_string(first_shard_ + j) : "") +
                               ": the loss is " + std::to_string(r.loss) + first_non_finite_parameter());
      graph_.g.backward(*graph_.loss);
      if (allreduce_) allreduce_->accumulate(), loss_sum += graph_.loss->value()(0, 0);
    }
    if (allreduce_) {  // the mean over every shard of every rank
      allreduce_->extra()[0] = loss_sum;
      allreduce_->reduce_mean(int(config_.shards));
      r.loss = double(allreduce_->extra()[0]) / double(config_.shards);
    }
    r.grad_norm = optim::clip_grad_norm(optimizer_.params(), config_.clip_norm > 0 ? config_.clip_norm : 1e300);
    if (!std::isfinite(r.grad_norm)) {
      for (const auto& p : optimizer_.params())
        for (Index i = 0; i < p.size(); ++i)
          if (!std::isfinite(double(p.slot->grad[i])))
            throw DtNonFiniteError(where() + ": the gradient of '" + p.name + "' is " +
                                   std::to_string(double(p.slot->grad[i])) + " at entry " + std::to_string(i));
      throw DtNonFiniteError(where() + ": the gradient norm is " + std::to_string(r.grad_norm));
    }
    optimizer_.step();
    ++step_;
    return r;
  }

  // Bytes each gradient collective carries (0 without shards: nothing is reduced).
  std::size_t allreduce_bytes() const { return allreduce_ ? allreduce_->bytes() : 0; }

  // The run's position: updates done, this rank's samplers' and dropouts' engines (shard 0's
  // under an unsharded run's keys). With the model's tensors and the optimizer's state
  // (io::save_checkpoint) that is all a run is.
  void save_state(io::StateWriter& w) const {
    w.u64("dt.step", std::uint64_t(step_));
    for (Index j = 0; j < local_shards_; ++j) {
      samplers_[std::size_t(j)].save_state(w, key("dt.sampler", first_shard_ + j));
      dropouts_[std::size_t(j)].save_state(w, key("dt.dropout", first_shard_ + j));
    }
  }
  void load_state(io::StateReader& r) {
    step_ = long(r.u64("dt.step"));
    for (Index j = 0; j < local_shards_; ++j) {
      samplers_[std::size_t(j)].load_state(r, key("dt.sampler", first_shard_ + j));
      dropouts_[std::size_t(j)].load_state(r, key("dt.dropout", first_shard_ + j));
    }
  }

 private:
  static constexpr std::uint64_t kShardStride = 0x5851F42D4C957F2Dull;  // shard k's seeds: + k * this
  static std::string key(const char* name, Index shard) {
    return shard == 0 ? std::string(name) : std::string(name) + ".shard" + std::to_string(shard);
  }
  static Index local_shard_count(const DtTrainerConfig& c, const dist::Communicator& comm) {
    if (c.shards % comm.size() != 0)
      throw ValueError("odm::offline::DtTrainer: shards " + std::to_string(c.shards) + " do not split over " +
                       std::to_string(comm.size()) + " ranks (shards must be a multiple of the rank count)");
    return c.shards / comm.size();
  }
  std::string where() const { return "odm::offline::DtTrainer: update " + std::to_string(step_); }

  std::string first_non_finite_parameter() const {
    for (const auto& p : optimizer_.params())
      for (Index i = 0; i < p.size(); ++i)
        if (!std::isfinite(double(p.slot->value[i])))
          return "; parameter '" + p.name + "' holds " + std::to_string(double(p.slot->value[i])) + " at entry " +
                 std::to_string(i);
    return "";
  }

  static void checked(const data::Dataset& d, const model::DtConfig& c) {
    const std::string op = "odm::offline::DtTrainer: dataset of body '" + d.body.name + "'";
    if (d.steps() == 0) throw ValueError(op + " has no steps");
    if (d.body.flat_obs_size() != c.state_dim || d.body.flat_action_size() != c.act_dim)
      throw ValueError(op + " has n_s, n_a = " + std::to_string(d.body.flat_obs_size()) + ", " +
                       std::to_string(d.body.flat_action_size()) + "; the model has " + std::to_string(c.state_dim) +
                       ", " + std::to_string(c.act_dim));
    if (d.statistics.obs_mean.size() != c.state_dim) throw ValueError(op + " has no statistics (Dataset::finish)");
  }

  void load(const data::WindowBatch& wb) {
    model::DtGraph<S>& G = graph_;
    const Index B = G.batch(), K = G.context(), rows = B * K;
    const Index ns = G.states.cols(), na = G.actions.cols(), last = model_->config().max_timestep - 1;
    G.states.value() = wb.observations.leftCols(ns).template cast<S>();
    G.actions.value() = wb.actions.leftCols(na).template cast<S>();
    G.target_actions->value() = G.actions.value();
    auto rtg = G.returns_to_go.value();
    Index* ts = G.timesteps.mutable_data();
    bool* v = G.valid.mutable_data();
    for (Index i = 0; i < rows; ++i) {
      rtg(i, 0) = S(wb.returns_to_go.data()[i]);
      ts[i] = std::min<Index>(Index(wb.timesteps.data()[i]), last);
      v[i] = wb.mask.data()[i];
    }
    G.masks_from_valid();
  }

  model::DecisionTransformer<S>* model_;
  DtTrainerConfig config_;
  Index local_shards_ = 1, first_shard_ = 0;
  model::DtGraph<S> graph_;
  std::vector<data::WindowSampler> samplers_;  // this rank's shards, in order
  std::vector<nn::Dropout<S>> dropouts_;
  optim::AdamW<S> optimizer_;
  std::optional<dist::GradientAllreduce<S>> allreduce_;  // shards > 1 only
  optim::LinearWarmup schedule_;
  long step_ = 0;
};

}  // namespace odm::offline
