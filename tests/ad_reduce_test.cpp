// Sums, means and broadcasts.
#include "support/test_support.hpp"

namespace odm::ad {
namespace {
using test::random_matrix;
using V = std::vector<Var<double>>;

TEST(Reduce, SumAndMeanOfEverything) {
  ODM_EXPECT_GRADIENTS([](Graph<double>& g, const V& v) { return g.let(sum(mul(v[0], v[0]))); },
                       std::vector{param("x", random_matrix(4, 3, 1))});
  ODM_EXPECT_GRADIENTS([](Graph<double>& g, const V& v) { return g.let(mean(v[0])); },
                       std::vector{param("x", random_matrix(4, 3, 2))});
}

TEST(Reduce, PerRowAndPerColumn) {
  for (auto build : std::vector<GraphBuilder>{
           [](Graph<double>& g, const V& v) { return g.let(rowwise_sum(v[0])); },
           [](Graph<double>& g, const V& v) { return g.let(rowwise_mean(v[0])); },
           [](Graph<double>& g, const V& v) { return g.let(colwise_sum(v[0])); },
           [](Graph<double>& g, const V& v) { return g.let(colwise_mean(tanh(v[0]))); }})
    ODM_EXPECT_GRADIENTS(build, std::vector{param("x", random_matrix(5, 4, 3))});
}

TEST(Reduce, ValuesAgreeWithEigen) {
  Graph<double> g;
  auto x = g.input(6, 5);
  const Eigen::MatrixXd xv = random_matrix(6, 5, 4);
  x.assign(xv);
  auto s = g.let(sum(x)), m = g.let(mean(x));
  auto rs = g.let(rowwise_sum(x)), rm = g.let(rowwise_mean(x));
  auto cs = g.let(colwise_sum(x)), cm = g.let(colwise_mean(x));
  g.forward();
  EXPECT_NEAR(s.value()(0, 0), xv.sum(), 1e-12);
  EXPECT_NEAR(m.value()(0, 0), xv.mean(), 1e-12);
  EXPECT_TRUE(rs.value().isApprox(xv.rowwise().sum()));
  EXPECT_TRUE(rm.value().isApprox(xv.rowwise().mean()));
  EXPECT_TRUE(cs.value().isApprox(xv.colwise().sum()));
  EXPECT_TRUE(cm.value().isApprox(xv.colwise().mean()));
}

TEST(Reduce, EmptySumIsZeroAndEmptyMeanIsRejected) {
  Graph<double> g;
  auto x = g.input(0, 3);
  auto s = g.let(sum(x));
  auto c = g.let(colwise_sum(x));
  g.forward();
  EXPECT_EQ(s.value()(0, 0), 0.0);
  EXPECT_EQ(c.value(), Eigen::RowVector3d::Zero());
  EXPECT_THROW((void)mean(x), ShapeError);
  EXPECT_THROW((void)colwise_mean(x), ShapeError);
  EXPECT_NO_THROW((void)rowwise_mean(x));  // zero rows of three: nothing to average, no division
}

TEST(Broadcast, BiasOverRows) {
  ODM_EXPECT_GRADIENTS(
      [](Graph<double>& g, const V& v) { return g.let(v[0] + broadcast_rows(v[1], 5)); },
      (std::vector{input("x", random_matrix(5, 4, 5)), param("b", random_matrix(1, 4, 6))}));
}

TEST(Broadcast, ColumnOverColumns) {
  ODM_EXPECT_GRADIENTS(
      [](Graph<double>& g, const V& v) { return g.let(mul(v[0], broadcast_cols(v[1], 4))); },
      (std::vector{input("x", random_matrix(5, 4, 7)), param("s", random_matrix(5, 1, 8))}));
}

TEST(Broadcast, LazyOperandAndZeroRows) {
  ODM_EXPECT_GRADIENTS(
      [](Graph<double>& g, const V& v) { return g.let(broadcast_rows(tanh(v[0]) * 2.0, 3)); },
      std::vector{param("b", random_matrix(1, 4, 9))});
  ODM_EXPECT_GRADIENTS(
      [](Graph<double>& g, const V& v) { return g.let(v[0] + broadcast_rows(v[1], 0)); },
      (std::vector{input("x", Eigen::MatrixXd(0, 4)), param("b", random_matrix(1, 4, 10))}));
}

TEST(Broadcast, RejectsNonVectors) {
  Graph<double> g;
  auto x = g.input(2, 3);
  EXPECT_THROW((void)broadcast_rows(x, 4), ShapeError);
  EXPECT_THROW((void)broadcast_cols(x, 4), ShapeError);
}

}  // namespace
}  // namespace odm::ad
