// Parameter initialisers. The random engine is always explicit, so a seed reproduces a model.
#pragma once

#include <cmath>
#include <random>

#include <Eigen/QR>

#include "odm/ad/var.hpp"

namespace odm::nn::init {

template <class S, Index R, Index C>
void uniform(const ad::Param<S, R, C>& p, double lo, double hi, std::mt19937_64& rng) {
  std::uniform_real_distribution<double> u(lo, hi);
  auto v = p.value();
  for (Index i = 0; i < v.rows(); ++i)
    for (Index j = 0; j < v.cols(); ++j) v(i, j) = S(u(rng));
}

template <class S, Index R, Index C>
void normal(const ad::Param<S, R, C>& p, double mean, double stddev, std::mt19937_64& rng) {
  std::normal_distribution<double> n(mean, stddev);
  auto v = p.value();
  for (Index i = 0; i < v.rows(); ++i)
    for (Index j = 0; j < v.cols(); ++j) v(i, j) = S(n(rng));
}

template <class S, Index R, Index C>
void constant(const ad::Param<S, R, C>& p, double value) {
  p.value().setConstant(S(value));
}

// Orthogonal init as torch.nn.init.orthogonal_ computes it: QR of a Gaussian matrix (transposed
// when it has more columns than rows), signs fixed by diag(R), scaled by gain. Rows (or columns)
// come out orthonormal; PPO uses gain sqrt(2) for hidden layers, 0.01 for the action head.
template <class S, Index R, Index C>
void orthogonal(const ad::Param<S, R, C>& p, double gain, std::mt19937_64& rng) {
  auto v = p.value();
  const Index rows = v.rows(), cols = v.cols();
  if (rows == 0 || cols == 0) return;
  const bool tall = rows >= cols;
  const Index r = tall ? rows : cols, c = tall ? cols : rows;
  std::normal_distribution<double> n(0.0, 1.0);
  Eigen::MatrixXd a(r, c);
  for (Index i = 0; i < r; ++i)
    for (Index j = 0; j < c; ++j) a(i, j) = n(rng);
  Eigen::HouseholderQR<Eigen::MatrixXd> qr(a);
  Eigen::MatrixXd q = qr.householderQ() * Eigen::MatrixXd::Identity(r, c);
  const auto& rr = qr.matrixQR();
  for (Index j = 0; j < c; ++j)
    if (rr(j, j) < 0) q.col(j) = -q.col(j);
  for (Index i = 0; i < rows; ++i)
    for (Index j = 0; j < cols; ++j) v(i, j) = S(gain * (tall ? q(i, j) : q(j, i)));
}

}  // namespace odm::nn::init
