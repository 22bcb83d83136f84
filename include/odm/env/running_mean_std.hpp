// RunningMeanStd: per-dimension mean and (population) variance of every sample seen so far.
//
// Batches are merged with the parallel formula of Chan, Golub and LeVeque (as SB3's
// RunningMeanStd does), which is exact up to rounding: after any sequence of batches, mean and var
// equal those of all samples at once. Unlike SB3 it starts from count 0 (not a 1e-4 pseudo-count),
// with mean 0 and var 1 until the first sample, so the statistics match a direct computation.
// state()/load_state() give the three numbers a checkpoint stores.
#pragma once

#include <cmath>
#include <span>
#include <string>

#include "odm/core/error.hpp"
#include "odm/dist/communicator.hpp"
#include "odm/env/morphology.hpp"
#include "odm/io/state_stream.hpp"

namespace odm::env {

class RunningMeanStd {
 public:
  struct State {
    Eigen::VectorXd mean, var;
    double count = 0;
  };

  explicit RunningMeanStd(Index dim = 0)
      : mean_(Eigen::VectorXd::Zero(dim)),
        var_(Eigen::VectorXd::Ones(dim)),
        batch_mean_(dim),
        batch_var_(dim) {}

  Index dim() const { return mean_.size(); }
  const Eigen::VectorXd& mean() const { return mean_; }
  const Eigen::VectorXd& var() const { return var_; }
  double count() const { return count_; }

  // Adds the rows of `batch` (samples x dim) as samples. Allocates nothing.
  void update(const Eigen::Ref<const RowMatrix<double>>& batch) {
    if (batch.cols() != dim())
      throw ShapeError("odm::env::RunningMeanStd::update: batch has " +
                       std::to_string(batch.cols()) + " columns, statistics have " +
                       std::to_string(dim()));
    const Index n = batch.rows();
    if (comm_ != nullptr && comm_->size() > 1) return update_global(batch);
    if (n == 0) return;
    batch_mean_ = batch.colwise().mean().transpose();
    batch_var_.setZero();
    for (Index r = 0; r < n; ++r)
      batch_var_.array() += (batch.row(r).transpose() - batch_mean_).array().square();
    batch_var_ /= double(n);
    merge(batch_mean_, batch_var_, double(n));
  }

  // Data-parallel runs (docs/design/0064): every update then counts the batches of all ranks, so
  // the replicas hold the same statistics as one process stepping every copy. Every rank must
  // call update() in step; null (the default) is one process.
  void set_communicator(dist::Communicator* comm) {
    comm_ = comm;
    sums_.setZero(dim() + 1);
  }

  State state() const { return {mean_, var_, count_}; }

  // The three numbers as snapshot fields <prefix>.mean, .var, .count (odm/env/snapshot.hpp).
  void save(io::StateWriter& w, const std::string& prefix) const {
    w.f64s(prefix + ".mean", std::span<const double>(mean_.data(), std::size_t(dim())));
    w.f64s(prefix + ".var", std::span<const double>(var_.data(), std::size_t(dim())));
    w.f64(prefix + ".count", count_);
  }
  void load(io::StateReader& r, const std::string& prefix) {
    State s{Eigen::VectorXd(dim()), Eigen::VectorXd(dim()), 0};
    r.f64s(prefix + ".mean", std::span<double>(s.mean.data(), std::size_t(dim())));
    r.f64s(prefix + ".var", std::span<double>(s.var.data(), std::size_t(dim())));
    s.count = r.f64(prefix + ".count");
    load_state(s);
  }

  void load_state(const State& s) {
    const std::string who = "odm::env::RunningMeanStd::load_state: ";
    if (s.mean.size() != dim() || s.var.size() != dim())
      throw ShapeError(who + "mean and var have " + std::to_string(s.mean.size()) + " and " +
                       std::to_string(s.var.size()) + " entries, expected " +
                       std::to_string(dim()));
    if (!std::isfinite(s.count) || s.count < 0)
      throw ValueError(who + "count must be finite and non-negative, got " +
                       std::to_string(s.count));
    if (!s.mean.allFinite() || !s.var.allFinite() || (s.var.array() < 0).any())
      throw ValueError(who + "mean must be finite and var finite and non-negative");
    mean_ = s.mean;
    var_ = s.var;
    count_ = s.count;
  }

 private:
  // The global batch's mean (sums, then one division) and variance about it, in two collectives.
  void update_global(const Eigen::Ref<const RowMatrix<double>>& batch) {
    sums_[0] = double(batch.rows());
    sums_.tail(dim()) = batch.colwise().sum().transpose();
    comm_->sum(std::span<double>(sums_.data(), std::size_t(sums_.size())));
    const double n = sums_[0];
    if (n == 0) return;
    batch_mean_ = sums_.tail(dim()) / n;
    batch_var_.setZero();
    for (Index r = 0; r < batch.rows(); ++r)
      batch_var_.array() += (batch.row(r).transpose() - batch_mean_).array().square();
    comm_->sum(std::span<double>(batch_var_.data(), std::size_t(dim())));
    batch_var_ /= n;
    merge(batch_mean_, batch_var_, n);
  }

  void merge(const Eigen::VectorXd& bmean, const Eigen::VectorXd& bvar, double bcount) {
    const double total = count_ + bcount;
    // m2 = var_a n_a + var_b n_b + delta^2 n_a n_b / n, written in place to avoid temporaries.
    for (Index d = 0; d < dim(); ++d) {
      const double delta = bmean[d] - mean_[d];
      const double m2 =
          var_[d] * count_ + bvar[d] * bcount + delta * delta * count_ * bcount / total;
      mean_[d] += delta * bcount / total;
      var_[d] = m2 / total;
    }
    count_ = total;
  }

  dist::Communicator* comm_ = nullptr;
  Eigen::VectorXd sums_;  // the count and the column sums, for update_global
  Eigen::VectorXd mean_, var_;
  double count_ = 0;
  Eigen::VectorXd batch_mean_, batch_var_;
};

}  // namespace odm::env
