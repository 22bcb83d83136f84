// The GEMM kernel against a naive triple loop, over every transposition and the shapes that
// exercise each path: few rows, few columns, edge tiles, K and N beyond one block, empty.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>
#include <tuple>
#include <vector>

#include "odm/kernels/gemm.hpp"

namespace odm::kernels {
namespace {

template <class S>
using Mat = Eigen::Matrix<S, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

template <class S>
Mat<S> random(Index r, Index c, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-1, 1);
  Mat<S> m(r, c);
  for (Index i = 0; i < m.size(); ++i) m.data()[i] = S(u(rng));
  return m;
}

template <class S>
void check(Index M, Index N, Index K, Trans ta, Trans tb, bool accumulate) {
  const Mat<S> a = ta == Trans::no ? random<S>(M, K, 1) : random<S>(K, M, 1);
  const Mat<S> b = tb == Trans::no ? random<S>(K, N, 2) : random<S>(N, K, 2);
  const Mat<S> c0 = random<S>(M, N, 3);
  Mat<S> c = accumulate ? c0 : Mat<S>::Constant(M, N, std::numeric_limits<S>::quiet_NaN());
  gemm<S>(M, N, K, a.data(), a.cols(), ta, b.data(), b.cols(), tb, c.data(), N, accumulate);
  double worst = 0;
  for (Index i = 0; i < M; ++i)
    for (Index j = 0; j < N; ++j) {
      long double ref = accumulate ? c0(i, j) : 0;
      for (Index k = 0; k < K; ++k)
        ref += (long double)(ta == Trans::no ? a(i, k) : a(k, i)) *
               (tb == Trans::no ? b(k, j) : b(j, k));
      worst = std::max(worst, double(std::abs(ref - (long double)c(i, j))));
    }
  // Worst-case rounding of a K-term sum of products of values in [-1, 1].
  const double tol = 4.0 * std::numeric_limits<S>::epsilon() * double(std::max<Index>(K, 1) + 1);
  EXPECT_LE(worst, tol) << M << "x" << N << "x" << K << " ta=" << int(ta) << " tb=" << int(tb)
                        << " acc=" << accumulate;
}

class GemmShapes : public ::testing::TestWithParam<std::tuple<Index, Index, Index>> {};

TEST_P(GemmShapes, FloatAndDoubleAllTranspositions) {
  const auto [M, N, K] = GetParam();
  for (Trans ta : {Trans::no, Trans::yes})
    for (Trans tb : {Trans::no, Trans::yes})
      for (bool acc : {false, true}) {
        check<float>(M, N, K, ta, tb, acc);
        check<double>(M, N, K, ta, tb, acc);
      }
}

INSTANTIATE_TEST_SUITE_P(
    Paths, GemmShapes,
    ::testing::Values(std::tuple<Index, Index, Index>{1, 1, 1}, std::tuple<Index, Index, Index>{1, 128, 128},
                      std::tuple<Index, Index, Index>{3, 40, 17}, std::tuple<Index, Index, Index>{64, 1, 128},
                      std::tuple<Index, Index, Index>{100, 5, 700}, std::tuple<Index, Index, Index>{13, 33, 9},
                      std::tuple<Index, Index, Index>{37, 70, 300}, std::tuple<Index, Index, Index>{24, 600, 20},
                      std::tuple<Index, Index, Index>{128, 128, 1280}, std::tuple<Index, Index, Index>{0, 4, 4},
                      std::tuple<Index, Index, Index>{4, 0, 4}, std::tuple<Index, Index, Index>{4, 4, 0},
                      std::tuple<Index, Index, Index>{7, 3, 200000}, std::tuple<Index, Index, Index>{20, 100, 300},
                      std::tuple<Index, Index, Index>{12, 530, 48}, std::tuple<Index, Index, Index>{25, 64, 16}));

TEST(Gemm, LeadingDimensionsLargerThanTheMatrix) {
  // C is a 3x4 block of a 3x10 buffer; A and B are blocks of wider buffers.
  Mat<double> a = random<double>(3, 9, 4), b = random<double>(5, 7, 5), c = Mat<double>::Zero(3, 10);
  gemm<double>(3, 4, 5, a.data(), 9, Trans::no, b.data(), 7, Trans::no, c.data(), 10, false);
  const Mat<double> ref = a.leftCols(5) * b.leftCols(4);
  EXPECT_LT((c.leftCols(4) - ref).cwiseAbs().maxCoeff(), 1e-14);
  EXPECT_EQ(c.rightCols(6), Mat<double>::Zero(3, 6));
}

// Threaded products split rows (or columns) into whole tiles; each element's sum over K keeps
// its order, so the result must equal the one-thread result bit for bit.
TEST(Gemm, ThreadedProductsEqualSerialOnes) {
  struct Shape { Index m, n, k; Trans ta, tb; };
  const Shape shapes[] = {{1280, 128, 128, Trans::no, Trans::yes}, {128, 128, 1280, Trans::yes, Trans::no},
                          {37, 700, 300, Trans::no, Trans::no}, {301, 45, 333, Trans::yes, Trans::yes}};
  for (const Shape& s : shapes)
    for (bool accumulate : {false, true}) {
      const Mat<float> a = s.ta == Trans::no ? random<float>(s.m, s.k, 4) : random<float>(s.k, s.m, 4);
      const Mat<float> b = s.tb == Trans::no ? random<float>(s.k, s.n, 5) : random<float>(s.n, s.k, 5);
      Mat<float> serial = random<float>(s.m, s.n, 6), threaded = serial;
      set_num_threads(1);
      gemm<float>(s.m, s.n, s.k, a.data(), a.cols(), s.ta, b.data(), b.cols(), s.tb, serial.data(), s.n,
                  accumulate);
      for (int threads : {2, 3}) {
        set_num_threads(threads);
        Mat<float> c = threaded;
        gemm<float>(s.m, s.n, s.k, a.data(), a.cols(), s.ta, b.data(), b.cols(), s.tb, c.data(), s.n,
                    accumulate);
        EXPECT_TRUE(c == serial) << s.m << "x" << s.n << "x" << s.k << " on " << threads << " threads";
      }
    }
  set_num_threads(1);
  EXPECT_THROW(set_num_threads(0), ValueError);
  EXPECT_EQ(num_threads(), 1);
}

}  // namespace
}  // namespace odm::kernels
