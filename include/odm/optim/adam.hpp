// Adam and AdamW as torch.optim.Adam / torch.optim.AdamW compute them (torch 1.13, foreach off):
//
//   Adam  (L2, coupled):      g += wd p
//   AdamW (decoupled):        p -= lr wd p
//   then m = b1 m + (1 - b1) g;   v = b2 v + (1 - b2) g^2;   t += 1
//        p -= lr (m / (1 - b1^t)) / (sqrt(v) / sqrt(1 - b2^t) + eps)
//
// Each parameter keeps its own step count t, as torch's state["step"] does: a frozen parameter,
// and one whose gradient no graph wrote since the last step (not `touched`: one model, many
// bodies, only the active body's modules in this step's graph; docs/design/0040), is skipped
// entirely (value, moments and t untouched: neither momentum nor weight decay moves it), so it
// later resumes its own bias correction, as torch skips a parameter whose grad is None. Moments are allocated once, when the optimizer is made; step() allocates
// nothing. The state is exposed by parameter name for checkpoints (io/checkpoint.hpp).
#pragma once

#include <cmath>
#include <string>
#include <string_view>
#include <vector>

#include "odm/nn/module.hpp"
#include "odm/optim/clip.hpp"

namespace odm::optim {

struct AdamOptions {
  double lr = 1e-3;
  double beta1 = 0.9;
  double beta2 = 0.999;
  double eps = 1e-8;
  double weight_decay = 0.0;  // L2 for Adam, decoupled for AdamW
};

enum class WeightDecay { coupled_l2, decoupled };

template <class S>
struct AdamParamState {
  long step = 0;
  Eigen::Array<S, Eigen::Dynamic, 1> exp_avg, exp_avg_sq;  // torch's names for m and v
};

template <class S, WeightDecay Decay>
class AdamBase {
 public:
  static constexpr const char* kind = Decay == WeightDecay::decoupled ? "AdamW" : "Adam";

  AdamBase(std::vector<nn::NamedParam<S>> params, AdamOptions options)
      : params_(std::move(params)), options_(options) {
    if (!(options.lr >= 0) || !(options.beta1 >= 0 && options.beta1 < 1) ||
        !(options.beta2 >= 0 && options.beta2 < 1) || !(options.eps > 0) ||
        !(options.weight_decay >= 0))
      throw ValueError(std::string("odm::optim::") + kind +
                       ": lr, weight_decay >= 0, betas in [0, 1), eps > 0");
    for (std::size_t i = 0; i < params_.size(); ++i)
      for (std::size_t j = 0; j < i; ++j)
        if (params_[i].name == params_[j].name)
          throw ValueError(std::string("odm::optim::") + kind + ": parameter name '" +
                           params_[i].name + "' appears twice");
    for (const auto& p : params_)
      state_.push_back({0, Eigen::Array<S, Eigen::Dynamic, 1>::Zero(p.size()),
                        Eigen::Array<S, Eigen::Dynamic, 1>::Zero(p.size())});
  }

  void step() {
    ++steps_;
    const S b1 = S(options_.beta1), b2 = S(options_.beta2), eps = S(options_.eps);
    const S wd = S(options_.weight_decay);
    const S decay = S(1 - options_.lr * options_.weight_decay);
    for (std::size_t i = 0; i < params_.size(); ++i) {
      const nn::NamedParam<S>& p = params_[i];
      const bool touched = p.slot->touched;
      p.slot->touched = false;  // consumed: the next step needs a new gradient
      if (p.frozen() || !touched) continue;
      AdamParamState<S>& st = state_[i];
      const long t = ++st.step;
      const double c1 = 1 - std::pow(options_.beta1, double(t));
      const double c2 = 1 - std::pow(options_.beta2, double(t));
      const S step_size = S(options_.lr / c1), rc2 = S(1 / std::sqrt(c2));
      Eigen::Map<Eigen::Array<S, Eigen::Dynamic, 1>> w(p.slot->value, p.size());
      Eigen::Map<const Eigen::Array<S, Eigen::Dynamic, 1>> g(p.slot->grad, p.size());
      auto& m = st.exp_avg;
      auto& v = st.exp_avg_sq;
      if constexpr (Decay == WeightDecay::decoupled) {
        if (options_.weight_decay != 0) w *= decay;
        m = b1 * m + (S(1) - b1) * g;
        v = b2 * v + (S(1) - b2) * g.square();
      } else if (options_.weight_decay != 0) {
        m = b1 * m + (S(1) - b1) * (g + wd * w);
        v = b2 * v + (S(1) - b2) * (g + wd * w).square();
      } else {
        m = b1 * m + (S(1) - b1) * g;
        v = b2 * v + (S(1) - b2) * g.square();
      }
      w -= step_size * m / (v.sqrt() * rc2 + eps);
    }
  }

  void set_lr(double lr) {
    if (!(lr >= 0)) throw ValueError(std::string("odm::optim::") + kind + ": lr must be >= 0");
    options_.lr = lr;
  }
  double lr() const { return options_.lr; }
  const AdamOptions& options() const { return options_; }
  // Calls of step(), whatever was frozen (each parameter's own count is in state()).
  long steps() const { return steps_; }
  const std::vector<nn::NamedParam<S>>& params() const { return params_; }

  // The state of parameter i, or of the parameter with this name (an error names a wrong one).
  const AdamParamState<S>& state(std::size_t i) const { return state_.at(i); }
  const AdamParamState<S>& state(std::string_view name) const { return state_[index_of(name)]; }
  std::size_t index_of(std::string_view name) const {
    for (std::size_t i = 0; i < params_.size(); ++i)
      if (params_[i].name == name) return i;
    throw ValueError(std::string("odm::optim::") + kind + ": no parameter named '" +
                     std::string(name) + "'");
  }

  // Restores parameter i's state (from a checkpoint); m and v must hold the parameter's size.
  void restore_state(std::size_t i, long step, const S* exp_avg, const S* exp_avg_sq) {
    if (step < 0) throw ValueError(std::string("odm::optim::") + kind + ": negative step");
    AdamParamState<S>& st = state_.at(i);
    st.step = step;
    st.exp_avg = Eigen::Map<const Eigen::Array<S, Eigen::Dynamic, 1>>(exp_avg, st.exp_avg.size());
    st.exp_avg_sq =
        Eigen::Map<const Eigen::Array<S, Eigen::Dynamic, 1>>(exp_avg_sq, st.exp_avg_sq.size());
  }
  void restore_steps(long steps) { steps_ = steps; }

 private:
  std::vector<nn::NamedParam<S>> params_;
  AdamOptions options_;
  std::vector<AdamParamState<S>> state_;
  long steps_ = 0;
};

// torch.optim.Adam: weight_decay is an L2 term added to the gradient.
template <class S>
using Adam = AdamBase<S, WeightDecay::coupled_l2>;
// torch.optim.AdamW: weight decay shrinks the weights directly (the paper's "Adam with weight
// decay 0.01").
template <class S>
using AdamW = AdamBase<S, WeightDecay::decoupled>;

}  // namespace odm::optim
