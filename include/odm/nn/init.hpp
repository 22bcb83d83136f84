// Parameter initialisers. The random engine is always explicit, so a seed reproduces a model.
#pragma once

#include <cmath>
#include <random>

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

}  // namespace odm::nn::init
