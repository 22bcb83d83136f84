// The README's usage snippet, compiled and run as written (with batches filled in).
#include <gtest/gtest.h>

#include <fstream>
#include <string>
#include <vector>

#include <odm/odm.hpp>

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
  odm::optim::AdamW<float> opt(odm::nn::parameters<float>(layer), {.lr = 1e-3});

  for (int step = 0; step < 1000; ++step) {      // allocates nothing after the first step
    x.assign(next_batch_x());                    // assign() checks shapes and throws on mismatch
    y.assign(next_batch_y());
    g.forward();
    g.backward(loss);                            // layer.weight.grad() now holds dloss/dW
    opt.step();                                  // moves what this step's graph touched
  // --- end ---
    if (step == 0) {
      EXPECT_TRUE(layer.weight.grad().allFinite());
      EXPECT_GT(layer.weight.grad().cwiseAbs().maxCoeff(), 0.0f);
    }
  }
  EXPECT_EQ(opt.state("weight").step, 1000);
}

// The snippet above is the README's, line for line (leading spaces aside).
TEST(Readme, SnippetMatchesTheReadme) {
  auto lines_of = [](std::istream& in, const std::string& begin, const std::string& end) {
    std::vector<std::string> out;
    bool inside = false;
    for (std::string line; std::getline(in, line);) {
      const auto first = line.find_first_not_of(' ');
      const std::string t = first == std::string::npos ? "" : line.substr(first);
      if (t == end && inside) break;
      if (inside && !t.empty()) out.push_back(t);
      if (t == begin) inside = true;
    }
    return out;
  };
  std::ifstream readme(std::string(ODM_TEST_DATA_DIR) + "/../../README.md");
  std::ifstream self(std::string(ODM_TEST_DATA_DIR) + "/../readme_example_test.cpp");
  ASSERT_TRUE(readme && self);
  auto doc = lines_of(readme, "```cpp", "```");
  const auto here = lines_of(self, "// --- from README.md ---", "// --- end ---");
  // The README starts with the one include and the using-directive this file has at the top.
  ASSERT_GE(doc.size(), 2u);
  EXPECT_EQ(doc[0].rfind("#include <odm/odm.hpp>", 0), 0u) << doc[0];
  EXPECT_EQ(doc[1], "using namespace odm::ad;");
  doc.erase(doc.begin(), doc.begin() + 2);
  if (!doc.empty() && doc.back() == "}") doc.pop_back();  // the loop's brace, after the marker here
  EXPECT_EQ(here, doc);
}

}  // namespace
