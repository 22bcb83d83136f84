// docs/ad.md's worked example, a node written outside odm, passes the same checks as odm's own.
#include "support/row_normalize.hpp"
#include "support/test_support.hpp"

namespace odm::ad {
namespace {
using V = std::vector<Var<double>>;

TEST(CustomNode, RowNormalizeGradient) {
  ODM_EXPECT_GRADIENTS([](Graph<double>& g, const V& v) { return g.let(example::row_normalize(v[0])); },
                       std::vector{param("x", test::random_matrix(4, 5, 1))});
  ODM_EXPECT_GRADIENTS(
      [](Graph<double>& g, const V& v) { return g.let(example::row_normalize(v[0] * 2.0 + v[1])); },
      (std::vector{param("x", test::random_matrix(3, 3, 2)), input("y", test::random_matrix(3, 3, 3))}));
}

TEST(CustomNode, RowNormalizeValues) {
  Graph<float> g;
  auto x = g.input(2, 2);
  x.assign((Eigen::Matrix2f() << 3, 4, 0, -2).finished());
  auto y = g.let(example::row_normalize(x));
  g.forward();
  EXPECT_TRUE(y.value().isApprox((Eigen::Matrix2f() << 0.6f, 0.8f, 0, -1).finished()));
}

}  // namespace
}  // namespace odm::ad
