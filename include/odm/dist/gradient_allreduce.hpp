// GradientAllreduce: data-parallel gradients in one collective per step.
//
// The gradients of every trainable parameter (and one "touched" flag per parameter: an optimizer
// moves only parameters whose gradient was written, docs/design/0040) are packed into one
// preallocated contiguous buffer, summed over the ranks in one Communicator::sum, and unpacked as
// the mean over the ranks: the gradient of the mean loss over the global batch when every rank's
// loss is the mean over an equal share of it. A parameter any rank touched is touched on all,
// so the replicas' optimizer steps stay identical. broadcast_parameters() gives every rank rank
// 0's values (the start of a run). Packing copies each gradient once (memory speed), which buys
// one collective per step without changing how parameters own their storage (docs/design/0064).
// `extra` values ride along in the same collective (a trainer's losses, say): written through
// extra() before average(), they come back summed over the ranks (not averaged).
#pragma once

#include <cstdint>
#include <span>
#include <vector>

#include "odm/dist/communicator.hpp"
#include "odm/nn/module.hpp"

namespace odm::dist {

template <class S>
class GradientAllreduce {
 public:
  GradientAllreduce(std::vector<nn::NamedParam<S>> params, Communicator& comm, std::size_t extra = 0)
      : params_(std::move(params)), comm_(comm) {
    std::size_t n = params_.size();  // the touched flags
    for (const auto& p : params_) n += std::size_t(p.size());
    gradient_values_ = n;
    buffer_.assign(n + extra, S(0));
  }

  std::size_t values() const { return buffer_.size(); }
  std::span<S> extra() { return std::span<S>(buffer_).subspan(gradient_values_); }
  std::size_t bytes() const { return buffer_.size() * sizeof(S); }
  Communicator& communicator() const { return comm_; }

  // Every rank's gradients averaged, in place, on every rank. Frozen parameters are skipped (the
  // same on every rank: freezing is part of the run's configuration).
  void average() {
    if (comm_.size() == 1) return;
    std::size_t at = 0;
    for (const auto& p : params_) {
      const std::size_t n = std::size_t(p.size());
      const bool live = !p.frozen() && p.touched();
      buffer_[at++] = live ? S(1) : S(0);
      if (live)
        std::copy(p.slot->grad, p.slot->grad + n, buffer_.begin() + std::ptrdiff_t(at));
      else
        std::fill(buffer_.begin() + std::ptrdiff_t(at), buffer_.begin() + std::ptrdiff_t(at + n), S(0));
      at += n;
    }
    reduce_mean(comm_.size());
  }

  // Gradient accumulation over micro-batches ("shards"), then one collective: clear() once,
  // accumulate() after each backward (adds the current gradients and touched flags into the
  // buffer), reduce_mean(count) sums the buffers over the ranks and writes sum / count back as the
  // gradients (count: the micro-batches over all ranks); clear() leaves the extra values alone. Accumulation adds in call order on a
  // rank and the collective adds in rank order (MpiCommunicator's ordered reduction), so R ranks
  // of one micro-batch each give the same bits as one process of R micro-batches.
  void clear() { std::fill(buffer_.begin(), buffer_.begin() + std::ptrdiff_t(gradient_values_), S(0)); }
  void accumulate() {
    std::size_t at = 0;
    for (const auto& p : params_) {
      const std::size_t n = std::size_t(p.size());
      if (!p.frozen() && p.touched()) {
        buffer_[at] = S(1);
        S* b = buffer_.data() + at + 1;
        for (std::size_t i = 0; i < n; ++i) b[i] += p.slot->grad[i];
      }
      at += n + 1;
    }
  }
  void reduce_mean(int count) {
    comm_.sum(std::span<S>(buffer_));  // the extra values too
    const S scale = S(1) / S(count);
    std::size_t at = 0;
    for (const auto& p : params_) {
      const std::size_t n = std::size_t(p.size());
      const bool any = buffer_[at++] > S(0);
      if (!p.frozen() && any) {
        for (std::size_t i = 0; i < n; ++i) p.slot->grad[i] = buffer_[at + i] * scale;
        p.slot->touched = true;
      }
      at += n;
    }
  }

  // Rank 0's parameter values on every rank.
  void broadcast_parameters() {
    if (comm_.size() == 1) return;
    for (const auto& p : params_) comm_.broadcast(std::span<S>(p.slot->value, std::size_t(p.size())), 0);
  }

 private:
  std::vector<nn::NamedParam<S>> params_;
  Communicator& comm_;
  std::size_t gradient_values_ = 0;
  std::vector<S> buffer_;
};

}  // namespace odm::dist
