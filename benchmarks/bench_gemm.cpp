// odm's GEMM against Eigen's product (the peer it replaces), same shapes, same run: the three
// products of a Linear layer's forward and backward at ODM's shapes, and a square one.
#include <benchmark/benchmark.h>

#include "odm/kernels/gemm.hpp"

namespace {

using odm::Index;
using odm::kernels::Trans;
using Mat = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

// shape ids: 0 = Y = X W^T (1280x128x128), 1 = dX = dY W, 2 = dW = dY^T X, 3 = 256^3
struct Shape {
  Index m, n, k;
  Trans ta, tb;
};
const Shape kShapes[] = {{1280, 128, 128, Trans::no, Trans::yes},
                         {1280, 128, 128, Trans::no, Trans::no},
                         {128, 128, 1280, Trans::yes, Trans::no},
                         {256, 256, 256, Trans::no, Trans::no}};

struct Operands {
  explicit Operands(const Shape& s)
      : a(s.ta == Trans::no ? Mat::Random(s.m, s.k) : Mat::Random(s.k, s.m)),
        b(s.tb == Trans::no ? Mat::Random(s.k, s.n) : Mat::Random(s.n, s.k)),
        c(Mat::Zero(s.m, s.n)) {}
  Mat a, b, c;
};

void set_rate(benchmark::State& state, const Shape& s) {
  state.counters["GFLOP/s"] = benchmark::Counter(2.0 * s.m * s.n * s.k,
                                                 benchmark::Counter::kIsIterationInvariantRate,
                                                 benchmark::Counter::kIs1000);
}

void BM_odm_gemm(benchmark::State& state) {
  const Shape& s = kShapes[state.range(0)];
  Operands o(s);
  for (auto _ : state) {
    odm::kernels::gemm<float>(s.m, s.n, s.k, o.a.data(), o.a.cols(), s.ta, o.b.data(), o.b.cols(),
                              s.tb, o.c.data(), s.n, false);
    benchmark::ClobberMemory();
  }
  set_rate(state, s);
}

void BM_eigen_product(benchmark::State& state) {
  const Shape& s = kShapes[state.range(0)];
  Operands o(s);
  for (auto _ : state) {
    if (s.ta == Trans::no && s.tb == Trans::no) o.c.noalias() = o.a * o.b;
    if (s.ta == Trans::no && s.tb == Trans::yes) o.c.noalias() = o.a * o.b.transpose();
    if (s.ta == Trans::yes && s.tb == Trans::no) o.c.noalias() = o.a.transpose() * o.b;
    benchmark::ClobberMemory();
  }
  set_rate(state, s);
}

BENCHMARK(BM_odm_gemm)->DenseRange(0, 3)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_eigen_product)->DenseRange(0, 3)->Unit(benchmark::kMicrosecond);

}  // namespace

#include "bench_main.hpp"
