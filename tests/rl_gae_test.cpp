// GAE and the rollout buffer: values worked out by hand (a truncation mid-rollout, terminations,
// a truncation at the last step, the rollout-end bootstrap), the same against the definition
// A_t = sum_k (gamma lambda)^k delta_{t+k} written independently, and bad input.
#include <gtest/gtest.h>

#include <random>
#include <vector>

#include "odm/rl/rollout_buffer.hpp"

namespace odm::rl {
namespace {

using E = StepEnd;

TEST(Gae, HandComputedMixOfEndings) {
  // gamma 0.5, lambda 0.5 (so gamma * lambda = 0.25); 4 steps of 3 copies.
  // copy 0: truncated at t=1 (V(final) = 4), runs on to the rollout end (V(last) = 6).
  // copy 1: terminated at t=0 and at t=3: the last value 100 and final values 1000 are ignored.
  // copy 2: truncated at the last step (V(final) = 2): the last value 50 is ignored.
  RowMatrix<double> r(4, 3), v(4, 3), fv = RowMatrix<double>::Constant(4, 3, 1000.0);
  r << 1, 1, 0,  0, 1, 0,  2, 1, 0,  1, 1, 2;
  v << 0.5, 2, 1,  1, 0, 1,  0, 4, 1,  2, 0, 1;
  fv(1, 0) = 4;
  fv(3, 2) = 2;
  const std::vector<E> ends = {E::none, E::terminated, E::none,   E::truncated, E::none, E::none,
                               E::none, E::none,       E::none,   E::none, E::terminated, E::truncated};
  Eigen::VectorXd last(3);
  last << 6, 100, 50;
  RowMatrix<double> adv, ret;
  compute_gae({r, v, ends, fv, last}, 0.5, 0.5, adv, ret);

  // copy 0, backwards: t3 delta = 1 + .5*6 - 2 = 2;  t2 delta = 2 + .5*2 - 0 = 3, A = 3 + .25*2;
  // t1 (truncated) delta = 0 + .5*4 - 1 = 1, chain cut;  t0 delta = 1 + .5*1 - .5 = 1, A = 1 + .25.
  // copy 1: t3 (terminated) delta = 1 - 0 = 1;  t2 delta = 1 + 0 - 4 = -3, A = -3 + .25;
  // t1 delta = 1 + .5*4 - 0 = 3, A = 3 + .25*(-2.75);  t0 (terminated) delta = 1 - 2 = -1.
  // copy 2: t3 (truncated) delta = 2 + .5*2 - 1 = 2;  t2 delta = .5 - 1, A = -.5 + .25*2 = 0;
  // t1 A = -.5 + 0;  t0 A = -.5 + .25*(-.5).
  RowMatrix<double> want_adv(4, 3), want_ret(4, 3);
  want_adv << 1.25, -1, -0.625,  1, 2.3125, -0.5,  3.5, -2.75, 0,  2, 1, 2;
  want_ret << 1.75, 1, 0.375,  2, 2.3125, 0.5,  3.5, 1.25, 1,  4, 1, 3;
  EXPECT_EQ(adv, want_adv);
  EXPECT_EQ(ret, want_ret);
}

// The definition, summed forwards, knowing nothing of the recursion.
double advantage_by_definition(const RowMatrix<double>& r, const RowMatrix<double>& v,
                               const std::vector<E>& ends, const RowMatrix<double>& fv,
                               const Eigen::VectorXd& last, double gamma, double lambda,
                               Index t0, Index i) {
  const Index T = r.rows(), N = r.cols();
  double sum = 0, weight = 1;
  for (Index t = t0; t < T; ++t) {
    const E end = ends[std::size_t(t * N + i)];
    double next = 0;
    if (end == E::truncated) next = fv(t, i);
    else if (end == E::none) next = t + 1 < T ? v(t + 1, i) : last[i];
    sum += weight * (r(t, i) + gamma * next - v(t, i));
    if (end != E::none) break;
    weight *= gamma * lambda;
  }
  return sum;
}

TEST(Gae, AgreesWithTheDefinitionOnRandomRollouts) {
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> u(-2, 2);
  std::uniform_int_distribution<int> kind(0, 9);
  const Index T = 37, N = 5;
  RowMatrix<double> r(T, N), v(T, N), fv(T, N);
  std::vector<E> ends(std::size_t(T * N));
  Eigen::VectorXd last(N);
  for (Index k = 0; k < T * N; ++k) {
    r.data()[k] = u(rng), v.data()[k] = u(rng), fv.data()[k] = u(rng);
    const int c = kind(rng);
    ends[std::size_t(k)] = c == 0 ? E::terminated : c == 1 ? E::truncated : E::none;
  }
  for (Index i = 0; i < N; ++i) last[i] = u(rng);
  for (auto [gamma, lambda] : {std::pair{0.99, 0.95}, {0.9, 0.1}, {1.0, 1.0}, {0.7, 0.0}}) {
    RowMatrix<double> adv, ret;
    compute_gae({r, v, ends, fv, last}, gamma, lambda, adv, ret);
    for (Index t = 0; t < T; ++t)
      for (Index i = 0; i < N; ++i) {
        const double want = advantage_by_definition(r, v, ends, fv, last, gamma, lambda, t, i);
        EXPECT_NEAR(adv(t, i), want, 1e-12) << "t " << t << " copy " << i << " gamma " << gamma;
        EXPECT_NEAR(ret(t, i), want + v(t, i), 1e-12);
      }
  }
}

TEST(Gae, LambdaOneGivesDiscountedReturnsLambdaZeroTheOneStepTarget) {
  RowMatrix<double> r(3, 1), v(3, 1), fv = RowMatrix<double>::Zero(3, 1);
  r << 1, 2, 3;
  v << 10, 20, 30;
  const std::vector<E> ends(3, E::none);
  Eigen::VectorXd last(1);
  last << 8;
  RowMatrix<double> adv, ret;
  compute_gae({r, v, ends, fv, last}, 0.5, 1.0, adv, ret);
  EXPECT_DOUBLE_EQ(ret(0, 0), 1 + 0.5 * 2 + 0.25 * 3 + 0.125 * 8);
  compute_gae({r, v, ends, fv, last}, 0.5, 0.0, adv, ret);
  EXPECT_DOUBLE_EQ(ret(0, 0), 1 + 0.5 * 20);
  EXPECT_DOUBLE_EQ(ret(2, 0), 3 + 0.5 * 8);
}

TEST(Gae, RejectsMismatchedShapesAndBadCoefficients) {
  RowMatrix<double> r = RowMatrix<double>::Zero(2, 2), v = RowMatrix<double>::Zero(2, 3);
  const std::vector<E> ends(4, E::none);
  Eigen::VectorXd last = Eigen::VectorXd::Zero(2);
  RowMatrix<double> adv, ret;
  EXPECT_THROW(compute_gae({r, v, ends, r, last}, 0.9, 0.9, adv, ret), ShapeError);
  EXPECT_THROW(compute_gae({r, r, std::vector<E>(3), r, last}, 0.9, 0.9, adv, ret), ShapeError);
  EXPECT_THROW(compute_gae({r, r, ends, r, Eigen::VectorXd::Zero(3)}, 0.9, 0.9, adv, ret),
               ShapeError);
  EXPECT_THROW(compute_gae({r, r, ends, r, last}, 1.5, 0.9, adv, ret), ValueError);
  EXPECT_THROW(compute_gae({r, r, ends, r, last}, 0.9, std::nan(""), adv, ret), ValueError);
  try {
    compute_gae({r, v, ends, r, last}, 0.9, 0.9, adv, ret);
    FAIL() << "mismatched values were accepted";
  } catch (const ShapeError& e) {
    EXPECT_NE(std::string(e.what()).find("values are 2x3"), std::string::npos) << e.what();
  }
}

TEST(RolloutBuffer, KeepsTruncationsAndFeedsGae) {
  RolloutBuffer<float> b(2, 2, 3, 1);
  EXPECT_EQ(b.samples(), 4);
  EXPECT_EQ(b.observations().rows(), 4);
  b.rewards << 1, 1, 1, 1;
  b.values << 0, 0, 0, 0;
  b.record_truncation(0, 1, Eigen::Vector3d(1, 2, 3).transpose());
  b.record_termination(1, 0);
  ASSERT_EQ(b.truncations(), 1);
  EXPECT_EQ(b.truncated_row(0), 1);
  EXPECT_EQ(b.truncated_observations(0, 1), Eigen::RowVector3f(1, 2, 3));
  b.set_final_value(0, 4.0);
  b.last_values << 10, 10;
  b.compute_advantages(0.5, 1.0);
  // copy 0: t1 terminated -> A = 1, t0 -> 1 + .5 * 0 + .5 * 1 = 1.5 (value 0 at t1, chain on).
  // copy 1: t0 truncated with V(final) 4 -> 1 + 2 = 3; t1 runs to the end -> 1 + .5 * 10 = 6.
  EXPECT_DOUBLE_EQ(b.advantages(0, 0), 1.5);
  EXPECT_DOUBLE_EQ(b.advantages(1, 0), 1.0);
  EXPECT_DOUBLE_EQ(b.advantages(0, 1), 3.0);
  EXPECT_DOUBLE_EQ(b.advantages(1, 1), 6.0);
  b.clear();
  EXPECT_EQ(b.truncations(), 0);
  EXPECT_EQ(b.ends[2], E::none);
  EXPECT_THROW(RolloutBuffer<float>(0, 2, 3, 1), ValueError);
}

}  // namespace
}  // namespace odm::rl
