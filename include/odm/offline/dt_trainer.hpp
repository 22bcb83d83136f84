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
#pragma once

#include <algorithm>
#include <cmath>
#include <string>

#include "odm/data/dataset.hpp"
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

  void validate() const {
    const std::string op = "odm::offline::DtTrainerConfig: ";
    if (batch <= 0) throw ValueError(op + "batch is " + std::to_string(batch) + ", must be positive");
    if (!(lr > 0) || !std::isfinite(lr)) throw ValueError(op + "lr is " + std::to_string(lr) + ", must be > 0");
    if (!(weight_decay >= 0)) throw ValueError(op + "weight_decay must be >= 0");
    if (warmup <= 0) throw ValueError(op + "warmup is " + std::to_string(warmup) + ", must be >= 1");
    if (!(clip_norm >= 0)) throw ValueError(op + "clip_norm must be >= 0");
    if (!(return_scale > 0) || !std::isfinite(return_scale))
      throw ValueError(op + "return_scale is " + std::to_string(return_scale) + ", must be positive and finite");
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
  // and of the model's sizes.
  DtTrainer(model::DecisionTransformer<S>& model, const data::Dataset& dataset, DtTrainerConfig config)
      : model_(&model),
        config_((config.validate(), config)),
        sampler_(checked(dataset, model.config()),
                 {.batch = config.batch, .window = model.config().context, .return_scale = config.return_scale,
                  .normalize_observations = true, .seed = config.seed * 1000003 + 17}),
        graph_(model, config.batch, model::DtGraphMode::training),
        dropout_(model.config().dropout, config.seed * 7919 + 3),
        optimizer_(nn::parameters<S>(model), {.lr = config.lr, .weight_decay = config.weight_decay}),
        schedule_{config.lr, config.warmup} {}

  long steps_done() const { return step_; }
  const DtTrainerConfig& config() const { return config_; }
  optim::AdamW<S>& optimizer() { return optimizer_; }
  model::DtGraph<S>& graph() { return graph_; }
  double lr_at(long step) const { return schedule_(step); }

  DtStepResult step() {
    DtStepResult r;
    r.step = step_;
    load(sampler_.sample());
    for (const auto& m : graph_.dropout_masks) dropout_.sample(m);
    r.lr = schedule_(step_);
    optimizer_.set_lr(r.lr);
    graph_.g.forward();
    r.loss = double(graph_.loss->value()(0, 0));
    const std::string where = "odm::offline::DtTrainer: update " + std::to_string(step_);
    if (!std::isfinite(r.loss))
      throw DtNonFiniteError(where + ": the loss is " + std::to_string(r.loss) + first_non_finite_parameter());
    graph_.g.backward(*graph_.loss);
    r.grad_norm = optim::clip_grad_norm(optimizer_.params(), config_.clip_norm > 0 ? config_.clip_norm : 1e300);
    if (!std::isfinite(r.grad_norm)) {
      for (const auto& p : optimizer_.params())
        for (Index i = 0; i < p.size(); ++i)
          if (!std::isfinite(double(p.slot->grad[i])))
            throw DtNonFiniteError(where + ": the gradient of '" + p.name + "' is " +
                                   std::to_string(double(p.slot->grad[i])) + " at entry " + std::to_string(i));
      throw DtNonFiniteError(where + ": the gradient norm is " + std::to_string(r.grad_norm));
    }
    optimizer_.step();
    ++step_;
    return r;
  }

  // The run's position: updates done, the sampler's and the dropout's engines. With the model's
  // tensors and the optimizer's state (io::save_checkpoint) that is all a run is.
  void save_state(io::StateWriter& w) const {
    w.u64("dt.step", std::uint64_t(step_));
    sampler_.save_state(w, "dt.sampler");
    dropout_.save_state(w, "dt.dropout");
  }
  void load_state(io::StateReader& r) {
    step_ = long(r.u64("dt.step"));
    sampler_.load_state(r, "dt.sampler");
    dropout_.load_state(r, "dt.dropout");
  }

 private:
  std::string first_non_finite_parameter() const {
    for (const auto& p : optimizer_.params())
      for (Index i = 0; i < p.size(); ++i)
        if (!std::isfinite(double(p.slot->value[i])))
          return "; parameter '" + p.name + "' holds " + std::to_string(double(p.slot->value[i])) + " at entry " +
                 std::to_string(i);
    return "";
  }

  static const data::Dataset& checked(const data::Dataset& d, const model::DtConfig& c) {
    const std::string op = "odm::offline::DtTrainer: dataset of body '" + d.body.name + "'";
    if (d.steps() == 0) throw ValueError(op + " has no steps");
    if (d.body.flat_obs_size() != c.state_dim || d.body.flat_action_size() != c.act_dim)
      throw ValueError(op + " has n_s, n_a = " + std::to_string(d.body.flat_obs_size()) + ", " +
                       std::to_string(d.body.flat_action_size()) + "; the model has " + std::to_string(c.state_dim) +
                       ", " + std::to_string(c.act_dim));
    if (d.statistics.obs_mean.size() != c.state_dim) throw ValueError(op + " has no statistics (Dataset::finish)");
    return d;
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
  data::WindowSampler sampler_;
  model::DtGraph<S> graph_;
  nn::Dropout<S> dropout_;
  optim::AdamW<S> optimizer_;
  optim::LinearWarmup schedule_;
  long step_ = 0;
};

}  // namespace odm::offline
