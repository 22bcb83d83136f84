// Adam with decoupled weight decay (AdamW, Loshchilov & Hutter), as torch.optim.AdamW computes it:
//
//   p -= lr wd p;   m = b1 m + (1 - b1) g;   v = b2 v + (1 - b2) g^2
//   p -= lr (m / (1 - b1^t)) / (sqrt(v / (1 - b2^t)) + eps)
//
// With weight_decay 0 it is plain Adam. Moments are allocated once, when the optimizer is made;
// frozen parameters are skipped (their moments keep their values).
#pragma once

#include <cmath>
#include <vector>

#include "odm/nn/module.hpp"

namespace odm::optim {

struct AdamOptions {
  double lr = 1e-3;
  double beta1 = 0.9;
  double beta2 = 0.999;
  double eps = 1e-8;
  double weight_decay = 0.0;  // decoupled
};

template <class S>
class Adam {
 public:
  Adam(std::vector<nn::NamedParam<S>> params, AdamOptions options)
      : params_(std::move(params)), options_(options) {
    if (!(options.lr >= 0) || !(options.beta1 >= 0 && options.beta1 < 1) ||
        !(options.beta2 >= 0 && options.beta2 < 1) || !(options.eps > 0) ||
        !(options.weight_decay >= 0))
      throw ValueError("odm::optim::Adam: lr, weight_decay >= 0, betas in [0, 1), eps > 0");
    for (const auto& p : params_) {
      m_.emplace_back(Eigen::Array<S, Eigen::Dynamic, 1>::Zero(p.size()));
      v_.emplace_back(Eigen::Array<S, Eigen::Dynamic, 1>::Zero(p.size()));
    }
  }

  void step() {
    ++t_;
    const double c1 = 1 - std::pow(options_.beta1, double(t_));
    const double c2 = 1 - std::pow(options_.beta2, double(t_));
    const S b1 = S(options_.beta1), b2 = S(options_.beta2);
    const S step = S(options_.lr / c1), rc2 = S(1 / std::sqrt(c2)), eps = S(options_.eps);
    const S decay = S(1 - options_.lr * options_.weight_decay);
    for (std::size_t i = 0; i < params_.size(); ++i) {
      const nn::NamedParam<S>& p = params_[i];
      if (p.frozen()) continue;
      Eigen::Map<Eigen::Array<S, Eigen::Dynamic, 1>> w(p.slot->value, p.size());
      Eigen::Map<const Eigen::Array<S, Eigen::Dynamic, 1>> g(p.slot->grad, p.size());
      auto& m = m_[i];
      auto& v = v_[i];
      if (options_.weight_decay != 0) w *= decay;
      m = b1 * m + (S(1) - b1) * g;
      v = b2 * v + (S(1) - b2) * g.square();
      w -= step * m / (v.sqrt() * rc2 + eps);
    }
  }

  void set_lr(double lr) { options_.lr = lr; }
  double lr() const { return options_.lr; }
  long steps() const { return t_; }
  const std::vector<nn::NamedParam<S>>& params() const { return params_; }

 private:
  std::vector<nn::NamedParam<S>> params_;
  AdamOptions options_;
  std::vector<Eigen::Array<S, Eigen::Dynamic, 1>> m_, v_;
  long t_ = 0;
};

// Scales all gradients so their joint L2 norm is at most max_norm; returns the norm before.
// A non-finite norm is reported, not hidden: the gradients are left as they are.
template <class S>
double clip_grad_norm(const std::vector<nn::NamedParam<S>>& params, double max_norm) {
  double sq = 0;
  for (const auto& p : params)
    if (!p.frozen())
      sq += Eigen::Map<const Eigen::Array<S, Eigen::Dynamic, 1>>(p.slot->grad, p.size())
                .template cast<double>()
                .square()
                .sum();
  const double norm = std::sqrt(sq);
  if (std::isfinite(norm) && norm > max_norm) {
    const S scale = S(max_norm / (norm + 1e-6));
    for (const auto& p : params)
      if (!p.frozen())
        Eigen::Map<Eigen::Array<S, Eigen::Dynamic, 1>>(p.slot->grad, p.size()) *= scale;
  }
  return norm;
}

}  // namespace odm::optim
