// Slices, concatenation, reshapes (token regrouping) and gathers.
#include "support/test_support.hpp"

namespace odm::ad {
namespace {
using test::random_matrix;
using V = std::vector<Var<double>>;

TEST(Slice, RowsAndColumns) {
  ODM_EXPECT_GRADIENTS([](Graph<double>& g, const V& v) { return g.let(slice_rows(v[0], 1, 3)); },
                       std::vector{param("x", random_matrix(5, 4, 1))});
  ODM_EXPECT_GRADIENTS([](Graph<double>& g, const V& v) { return g.let(slice_cols(v[0], 2, 2)); },
                       std::vector{param("x", random_matrix(5, 4, 2))});
}

TEST(Slice, OverlappingSlicesOfOneValueAccumulate) {
  ODM_EXPECT_GRADIENTS(
      [](Graph<double>& g, const V& v) {
        auto h = g.let(tanh(v[0]));
        return g.let(mul(slice_cols(h, 0, 3), slice_cols(h, 1, 3)) + slice_rows(slice_cols(h, 0, 3), 0, 4));
      },
      std::vector{param("x", random_matrix(4, 4, 3))});
}

TEST(Slice, OfALazyExpressionAndEmpty) {
  ODM_EXPECT_GRADIENTS(
      [](Graph<double>& g, const V& v) { return g.let(slice_cols(v[0] * 2.0 + v[1], 1, 2)); },
      (std::vector{param("x", random_matrix(3, 4, 4)), input("y", random_matrix(3, 4, 5))}));
  ODM_EXPECT_GRADIENTS([](Graph<double>& g, const V& v) { return g.let(slice_rows(v[0], 2, 0)); },
                       std::vector{param("x", random_matrix(3, 4, 6))});
}

TEST(Slice, OutOfRange) {
  Graph<double> g;
  auto x = g.input(3, 4);
  try {
    (void)slice_cols(x, 2, 3);
    FAIL();
  } catch (const ShapeError& e) {
    EXPECT_STREQ(e.what(), "odm::ad::slice_cols: range [2, 5) is outside the columns of a 3x4 operand");
  }
  EXPECT_THROW((void)slice_rows(x, -1, 1), ShapeError);
}

TEST(Concat, RowsAndColumnsOfThreeParts) {
  ODM_EXPECT_GRADIENTS(
      [](Graph<double>& g, const V& v) { return g.let(concat_rows(v[0], tanh(v[1]), v[2] * 2.0)); },
      (std::vector{param("a", random_matrix(2, 3, 7)), input("b", random_matrix(1, 3, 8)),
                   param("c", random_matrix(3, 3, 9))}));
  ODM_EXPECT_GRADIENTS(
      [](Graph<double>& g, const V& v) { return g.let(concat_cols(v[0], v[1], v[0])); },
      (std::vector{param("a", random_matrix(3, 2, 10)), input("b", random_matrix(3, 1, 11))}));
}

TEST(Concat, ValuesAndEmptyPart) {
  Graph<double> g;
  auto a = g.input(2, 2), b = g.input(2, 0), c = g.input(2, 1);
  const Eigen::MatrixXd av = random_matrix(2, 2, 12), cv = random_matrix(2, 1, 13);
  a.assign(av);
  c.assign(cv);
  auto y = g.let(concat_cols(a, b, c));
  g.forward();
  Eigen::MatrixXd want(2, 3);
  want << av, cv;
  EXPECT_EQ(y.value(), want);
  EXPECT_THROW((void)concat_rows(a, c), ShapeError);
  EXPECT_THROW((void)concat_cols(a, g.input(3, 1)), ShapeError);
}

TEST(Regroup, MergeAndSplitTokenRows) {
  // 2 steps x 3 joints x 4 features: token rows -> step rows and back.
  ODM_EXPECT_GRADIENTS([](Graph<double>& g, const V& v) { return g.let(merge_rows(v[0], 3)); },
                       std::vector{param("tokens", random_matrix(6, 4, 14))});
  ODM_EXPECT_GRADIENTS([](Graph<double>& g, const V& v) { return g.let(split_rows(tanh(v[0]), 3)); },
                       std::vector{param("steps", random_matrix(2, 12, 15))});
  ODM_EXPECT_GRADIENTS([](Graph<double>& g, const V& v) { return g.let(reshape(v[0], 3, 4)); },
                       std::vector{param("x", random_matrix(2, 6, 16))});
}

TEST(Regroup, LayoutIsTokenMajor) {
  Graph<double> g;
  auto tokens = g.input(6, 2);  // rows: (step 0: joints 0..2), (step 1: joints 0..2)
  Eigen::MatrixXd t(6, 2);
  t << 0, 1, 10, 11, 20, 21, 100, 101, 110, 111, 120, 121;
  tokens.assign(t);
  auto steps = g.let(merge_rows(tokens, 3));
  auto back = g.let(split_rows(steps, 3));
  g.forward();
  Eigen::MatrixXd want(2, 6);
  want << 0, 1, 10, 11, 20, 21, 100, 101, 110, 111, 120, 121;
  EXPECT_EQ(steps.value(), want);
  EXPECT_EQ(back.value(), t);
  EXPECT_THROW((void)merge_rows(tokens, 4), ShapeError);
  EXPECT_THROW((void)split_rows(tokens, 3), ShapeError);
  EXPECT_THROW((void)reshape(tokens, 5, 2), ShapeError);
}

TEST(Gather, EmbeddingLookupWithRepeats) {
  GraphBuilder build = [](Graph<double>& g, const V& v) {
    Indices idx = g.indices(5);
    idx.assign(Eigen::Array<Index, 5, 1>(3, 0, 3, 1, 3));
    return g.let(gather_rows(v[0], idx));
  };
  ODM_EXPECT_GRADIENTS(build, std::vector{param("table", random_matrix(4, 3, 17))});
  Graph<double> g;
  Param<double> table(4, 3);
  table.assign(random_matrix(4, 3, 18));
  Indices idx = g.indices(2);
  idx.assign(Eigen::Array<Index, 2, 1>(2, 2));
  auto y = g.let(gather_rows(table, idx));
  g.forward();
  EXPECT_EQ(y.value().row(0), table.value().row(2));
  EXPECT_EQ(y.value().row(1), table.value().row(2));
}

TEST(Gather, IndexOutOfRangeIsAClearError) {
  Graph<float> g;
  Param<float> table(10, 2);
  Indices idx = g.indices(4);
  idx.assign(Eigen::Array<Index, 4, 1>(0, 9, 17, 1));
  (void)g.let(gather_rows(table, idx));
  try {
    g.forward();
    FAIL();
  } catch (const ValueError& e) {
    EXPECT_STREQ(e.what(),
                 "odm::ad::gather_rows: index 17 at position 2 is outside the table's 10 rows");
  }
  idx.assign(Eigen::Array<Index, 4, 1>(0, 9, -1, 1));
  EXPECT_THROW(g.forward(), ValueError);
  EXPECT_THROW(idx.assign(Eigen::Array<Index, 3, 1>(0, 1, 2)), ShapeError);
}

TEST(Gather, NoIndices) {
  GraphBuilder build = [](Graph<double>& g, const V& v) {
    return g.let(gather_rows(v[0], g.indices(0)));
  };
  ODM_EXPECT_GRADIENTS(build, std::vector{param("table", random_matrix(4, 3, 19))});
}

}  // namespace
}  // namespace odm::ad
