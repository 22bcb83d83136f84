// A steady-state training step allocates nothing: every value, adjoint and scratch buffer was
// bound when the graph was built. Checked two ways at once: Eigen's EIGEN_RUNTIME_NO_MALLOC, and
// the tests' allocation counter (every operator new and, outside sanitizer builds, every malloc
// of any library in the process).
#include "support/allocation_counter.hpp"  // first: replaces the allocators

#include <atomic>
#include <vector>

namespace {
std::atomic<long> g_eigen_refusals{0};
}
#define EIGEN_RUNTIME_NO_MALLOC
// Eigen reports a forbidden allocation through eigen_assert, which NDEBUG would silence.
#define eigen_assert(x)                    \
  do {                                     \
    if (!(x)) ++::g_eigen_refusals;        \
  } while (false)

#include "odm/nn/embedding.hpp"
#include "odm/nn/transformer.hpp"
#include "support/test_support.hpp"

namespace odm::ad {
namespace {

// The process-wide counter (support/allocation_counter.hpp) and Eigen's refusals at once.
struct Window {
  Window() {
    g_eigen_refusals = 0;
    Eigen::internal::set_is_malloc_allowed(false);
  }
  ~Window() { Eigen::internal::set_is_malloc_allowed(true); }
  test::AllocationWindow counter;
};

// Runs step() `steps` times inside a Window and expects no allocation seen by either counter.
template <class Step>
void expect_no_allocation(Step&& step, int steps) {
  long allocations = 0, refusals = 0;
  {
    Window w;
    for (int i = 0; i < steps; ++i) step();
    allocations = w.counter.count();
    refusals = g_eigen_refusals;
  }
  EXPECT_EQ(allocations, 0);
  EXPECT_EQ(refusals, 0);
}

TEST(NoMalloc, TheCountersSeeAllocations) {
  // Without this the other tests could pass by counting nothing.
  long counted = 0, refused = 0;
  {
    Window w;
    std::vector<int>* v = new std::vector<int>(100);
    delete v;
    Eigen::MatrixXf m(64, 64);  // Eigen heap allocation while forbidden
    (void)m;
    counted = w.counter.count();
    refused = g_eigen_refusals;
  }
  EXPECT_GE(counted, 2);
  EXPECT_GE(refused, 1);
}

template <class S>
void mlp_steady_state() {
  using Mat = Eigen::Matrix<S, Dynamic, Dynamic, Eigen::RowMajor>;
  const Index batch = 64, in = 16, hidden = 128, out = 4;
  Param<S> w1(hidden, in), b1(1, hidden), gain(1, hidden), bias(1, hidden), w2(out, hidden),
      b2(1, out);
  w1.assign(test::random_matrix(hidden, in, 1).cast<S>() * S(0.25));
  w2.assign(test::random_matrix(out, hidden, 2).cast<S>() * S(0.1));
  gain.value().setOnes();
  std::vector<Param<S>*> params{&w1, &b1, &gain, &bias, &w2, &b2};

  Graph<S> g;
  auto x = g.input(batch, in);
  auto y = g.input(batch, out);
  auto h = g.let(relu(layer_norm(matmul(x, transpose(w1)) + broadcast_rows(b1, batch), gain, bias)));
  auto pred = g.let(matmul(h, transpose(w2)) + broadcast_rows(b2, batch));
  auto loss = g.let(mse(pred, y));

  const Mat xs = test::random_matrix(batch, in, 3).cast<S>();
  const Mat ys = (xs.leftCols(out).array() * S(2)).sin().matrix();
  auto step = [&] {
    x.value() = xs;
    y.value() = ys;
    g.forward();
    g.backward(loss);
    for (Param<S>* p : params) p->value() -= S(0.05) * p->grad();
  };
  step();  // warm-up: the GEMM pack buffer of this thread is created here
  const S first = loss.value()(0, 0);
  expect_no_allocation(step, 20);
  EXPECT_LT(loss.value()(0, 0), first);  // the steps did real work
}

TEST(NoMalloc, MlpWithLayerNormFloat) { mlp_steady_state<float>(); }
TEST(NoMalloc, MlpWithLayerNormDouble) { mlp_steady_state<double>(); }

TEST(NoMalloc, EveryOpInSteadyState) {
  const Index n = 12, a = 4;
  Graph<float> g;
  Param<float> table(10, 8), w(a, 8), ls(1, a), gain(1, 8), bias(1, 8);
  table.assign(test::random_matrix(10, 8, 4).cast<float>());
  w.assign(test::random_matrix(a, 8, 5).cast<float>());
  gain.value().setOnes();
  Indices idx = g.indices(n);
  for (Index i = 0; i < n; ++i) idx.values()(i) = (i * 7) % 10;
  Mask causal = g.mask(3, 3), keep = g.mask(n, a);
  causal.values() << true, false, false, true, true, false, true, true, true;
  keep.values().col(3).setConstant(false);
  auto act = g.input(n, a);
  act.value().setRandom();

  auto e = g.let(layer_norm(gather_rows(table, idx), gain, bias));
  auto tok = g.let(merge_rows(e, 3));                                   // 4 x 24
  auto back = g.let(split_rows(tok, 3));                                // 12 x 8
  auto att = g.let(softmax(slice_cols(matmul(back, transpose(back)), 0, 3), causal));
  auto lsm = g.let(log_softmax(concat_cols(att, slice_cols(back, 0, 2))));
  auto mu = g.let(tanh(matmul(back, transpose(w))) +
                  slice_cols(sigmoid(exp(log(square(lsm) + 1.0f))), 0, a) * 0.1f);
  Param<float> wl(a, a), bl(1, a);
  auto lp = g.let(gaussian_log_prob(linear(mu, wl, bl), ls, act, keep));
  auto kl = g.let(gaussian_kl(mu, ls, act, ls, keep));
  auto ent = g.let(gaussian_entropy(ls, keep));
  auto clipped = g.let(min(mul(exp(lp), broadcast_cols(rowwise_mean(kl), 1)),
                           clamp(exp(lp), 0.8f, 1.2f)));
  auto loss = g.let(mean(clipped) - mean(ent) * 0.01f + sum(colwise_mean(max(lsm, -lsm))) +
                    masked_mse(mu, act, keep) + sum(concat_rows(relu(lp), kl - 1.0f)) / 100.0f);
  auto step = [&] {
    g.forward();
    g.backward(loss);
  };
  step();
  expect_no_allocation(step, 5);
  EXPECT_TRUE(table.grad().allFinite());
  EXPECT_TRUE(std::isfinite(loss.value()(0, 0)));
}

TEST(NoMalloc, TransformerStackWithEmbeddingsAndMasks) {
  const Index batch = 4, t = 5, width = 16;
  std::mt19937_64 rng(6);
  nn::TransformerStack<float, 2, 16> stack(2, width, nn::BlockOptions{32});
  nn::Embedding<float, 16> position(t);
  stack.reset(rng);
  position.reset(rng);
  Graph<float> g;
  auto x = g.input<Dynamic, 16>(batch * t, width);
  x.value() = test::random_matrix(batch * t, width, 7).cast<float>();
  Indices pos = g.indices(batch * t);
  for (Index i = 0; i < batch * t; ++i) pos.values()(i) = i % t;
  nn::AttentionContext ctx{batch, true, g.mask(batch, t)};
  ctx.key_mask->values().col(t - 1).setConstant(false);
  auto h = g.let(x + position(pos));
  auto y = stack(g, h, ctx);
  auto loss = g.let(mean(square(y)));
  auto params = nn::parameters<float>(stack);
  auto step = [&] {
    g.forward();
    g.backward(loss);
    for (auto& p : params)
      Eigen::Map<Eigen::ArrayXf>(p.slot->value, p.size()) -=
          0.01f * Eigen::Map<const Eigen::ArrayXf>(p.slot->grad, p.size());
  };
  step();
  expect_no_allocation(step, 5);
  EXPECT_TRUE(std::isfinite(loss.value()(0, 0)));
}

}  // namespace
}  // namespace odm::ad
