// Learning-rate schedules as small value types: lr(step) for step = 0, 1, 2, ... (the value to
// use for the step()-th update, counted from 0). They match torch.optim.lr_scheduler:
//   ConstantLr                 -> no scheduler
//   LinearDecay{lr, floor, n}  -> LinearLR(start_factor=1, end_factor=floor/lr, total_iters=n)
//   LinearWarmup{lr, w}        -> LambdaLR(lambda s: min((s + 1) / w, 1))
//   CosineWithWarmup{...}      -> SequentialLR([LinearLR(start_factor=f, total_iters=w),
//                                  CosineAnnealingLR(T_max=total-w, eta_min=floor)], [w])
// (tests/torch/make_optim_golden.py). Use: optimizer.set_lr(schedule(step)); optimizer.step().
#pragma once

#include <algorithm>
#include <cmath>
#include <numbers>
#include <string>

#include "odm/core/error.hpp"

namespace odm::optim {

struct ConstantLr {
  double lr;
  double operator()(long) const { return lr; }
};

// From lr at step 0 down to floor at step `steps`, then floor.
struct LinearDecay {
  double lr;
  double floor;
  long steps;
  double operator()(long step) const {
    if (steps <= 0) throw ValueError("odm::optim::LinearDecay: steps must be > 0");
    const double t = double(std::clamp(step, 0L, steps)) / double(steps);
    return lr + (floor - lr) * t;
  }
};

// The Decision Transformer's warm-up: LambdaLR(lambda s: min((s + 1) / warmup, 1)), i.e. the
// step-th update uses peak (step + 1) / warmup until step warmup - 1, then peak.
struct LinearWarmup {
  double peak;
  long warmup;
  double operator()(long step) const {
    if (warmup <= 0) throw ValueError("odm::optim::LinearWarmup: warmup must be > 0");
    if (step < 0) step = 0;
    return peak * std::min(double(step + 1) / double(warmup), 1.0);
  }
};

// Linear warm-up from start_factor * peak to peak over `warmup` steps, then a half cosine from
// peak to floor at step `total`, then floor.
struct CosineWithWarmup {
  double peak;
  long warmup;
  long total;
  double floor = 0.0;
  double start_factor = 0.0;
  double operator()(long step) const {
    if (warmup < 0 || total <= warmup)
      throw ValueError("odm::optim::CosineWithWarmup: needs 0 <= warmup < total (warmup " +
                       std::to_string(warmup) + ", total " + std::to_string(total) + ")");
    if (step < 0) step = 0;
    if (step < warmup)
      return peak * (start_factor + (1 - start_factor) * double(step) / double(warmup));
    if (step >= total) return floor;
    const double t = double(step - warmup) / double(total - warmup);
    return floor + (peak - floor) * 0.5 * (1 + std::cos(std::numbers::pi * t));
  }
};

}  // namespace odm::optim
