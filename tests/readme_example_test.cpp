// The README's usage snippet, compiled and run as written (with batches filled in).
#include <gtest/gtest.h>

#include <odm/ad.hpp>
#include <odm/nn/linear.hpp>

namespace {

Eigen::MatrixXf next_batch_x() { return Eigen::MatrixXf::Random(64, 128); }
Eigen::MatrixXf next_batch_y() { return Eigen::MatrixXf::Random(64, 64).cwiseAbs(); }

TEST(Readme, UsageSnippetRuns) {
  using namespace odm::ad;
  // --- from README.md ---
  odm::nn::Linear<float, 128, 64> layer;         // compile-time widths are checked at compile time
  std::mt19937_64 rng(1);
  layer.reset(rng);

  Graph<float> g;                                // one graph per batch shape; storage bound once
  auto x = g.input<Dynamic, 128>(64, 128);
  auto y = g.input(64, 64);
  auto h = g.let(relu(layer(x)));                // a statement: fused, shapes checked here
  auto loss = g.let(mse(h, y));

  for (int step = 0; step < 1000; ++step) {      // allocates nothing after the first step
    x.assign(next_batch_x());                    // assign() checks shapes and throws on mismatch
    y.assign(next_batch_y());
    g.forward();
    g.backward(loss);                            // layer.weight.grad() now holds dloss/dW
  // --- end ---
    if (step == 0) {
      EXPECT_TRUE(layer.weight.grad().allFinite());
      EXPECT_GT(layer.weight.grad().cwiseAbs().maxCoeff(), 0.0f);
    }
  }
}

}  // namespace
