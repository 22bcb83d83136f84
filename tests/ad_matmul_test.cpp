// matmul with every transposition, lazy and repeated operands, and degenerate shapes.
#include "support/test_support.hpp"

namespace odm::ad {
namespace {
using test::random_matrix;
using V = std::vector<Var<double>>;

TEST(Matmul, PlainGradient) {
  ODM_EXPECT_GRADIENTS([](Graph<double>& g, const V& v) { return g.let(matmul(v[0], v[1])); },
                       (std::vector{input("a", random_matrix(5, 4, 1)),
                                    param("b", random_matrix(4, 3, 2))}));
}

TEST(Matmul, TransposedRightOperand) {
  // The Linear layer's x W^T.
  ODM_EXPECT_GRADIENTS(
      [](Graph<double>& g, const V& v) { return g.let(matmul(v[0], transpose(v[1]))); },
      (std::vector{input("x", random_matrix(6, 4, 3)), param("W", random_matrix(3, 4, 4))}));
}

TEST(Matmul, TransposedLeftOperand) {
  ODM_EXPECT_GRADIENTS(
      [](Graph<double>& g, const V& v) { return g.let(matmul(transpose(v[0]), v[1])); },
      (std::vector{param("a", random_matrix(4, 5, 5)), input("b", random_matrix(4, 3, 6))}));
}

TEST(Matmul, BothTransposed) {
  ODM_EXPECT_GRADIENTS(
      [](Graph<double>& g, const V& v) { return g.let(matmul(transpose(v[0]), transpose(v[1]))); },
      (std::vector{param("a", random_matrix(4, 5, 7)), input("b", random_matrix(3, 4, 8))}));
}

TEST(Matmul, LazyOperandsAreMaterialised) {
  ODM_EXPECT_GRADIENTS(
      [](Graph<double>& g, const V& v) { return g.let(tanh(matmul(relu(v[0]) + v[2], v[1]))); },
      (std::vector{param("a", test::away_from(random_matrix(3, 4, 9), {0.0})),
                   param("b", random_matrix(4, 2, 10)), input("c", random_matrix(3, 4, 11))}));
}

TEST(Matmul, SameOperandBothSides) {
  // Gram matrix x x^T: one slot receives both adjoints.
  ODM_EXPECT_GRADIENTS(
      [](Graph<double>& g, const V& v) { return g.let(matmul(v[0], transpose(v[0]))); },
      std::vector{param("x", random_matrix(4, 3, 12))});
}

TEST(Matmul, ConstantOperandGetsNoGradient) {
  ODM_EXPECT_GRADIENTS([](Graph<double>& g, const V& v) { return g.let(matmul(v[0], v[1])); },
                       (std::vector{constant("data", random_matrix(7, 4, 13)),
                                    param("W", random_matrix(4, 4, 14))}));
}

TEST(Matmul, BatchOneAndOneByOne) {
  ODM_EXPECT_GRADIENTS(
      [](Graph<double>& g, const V& v) { return g.let(matmul(v[0], transpose(v[1]))); },
      (std::vector{input("x", random_matrix(1, 9, 15)), param("W", random_matrix(17, 9, 16))}));
  ODM_EXPECT_GRADIENTS([](Graph<double>& g, const V& v) { return g.let(matmul(v[0], v[1])); },
                       (std::vector{input("a", random_matrix(1, 1, 17)),
                                    param("b", random_matrix(1, 1, 18))}));
}

TEST(Matmul, EmptyInnerDimensionGivesZeros) {
  Graph<double> g;
  auto a = g.input(3, 0), b = g.input(0, 2);
  auto c = g.let(matmul(a, b));
  c.value().setConstant(std::nan(""));
  g.forward();
  EXPECT_EQ(c.value(), Eigen::MatrixXd::Zero(3, 2));
  ODM_EXPECT_GRADIENTS([](Graph<double>& gg, const V& v) { return gg.let(matmul(v[0], v[1])); },
                       (std::vector{input("a", Eigen::MatrixXd(0, 4)),
                                    param("b", random_matrix(4, 2, 19))}));
}

TEST(Matmul, ValuesAgreeWithEigenAtOdmShapes) {
  Graph<float> g;
  auto x = g.input(1280, 128);
  Param<float> w(128, 128);
  x.assign(random_matrix(1280, 128, 20).cast<float>());
  w.assign(random_matrix(128, 128, 21).cast<float>());
  auto y = g.let(matmul(x, transpose(w)));
  g.forward();
  const Eigen::MatrixXf ref = x.value() * w.value().transpose();
  EXPECT_LT((y.value() - ref).cwiseAbs().maxCoeff(), 1e-4f);
}

TEST(Matmul, InnerDimensionMismatch) {
  Graph<double> g;
  auto a = g.input(3, 4), b = g.input(5, 2);
  try {
    (void)matmul(a, b);
    FAIL();
  } catch (const ShapeError& e) {
    EXPECT_NE(std::string(e.what()).find("odm::ad::matmul: inner dimensions differ"),
              std::string::npos);
    EXPECT_NE(std::string(e.what()).find("3x4 and 5x2"), std::string::npos) << e.what();
  }
  EXPECT_NO_THROW((void)matmul(a, transpose(g.input(2, 4))));
}

}  // namespace
}  // namespace odm::ad

namespace odm::ad {
namespace {

TEST(Linear, FusedAffineGradients) {
  ODM_EXPECT_GRADIENTS(
      [](Graph<double>& g, const V& v) { return g.let(linear(v[0], v[1], v[2])); },
      (std::vector{input("x", random_matrix(5, 4, 30)), param("W", random_matrix(3, 4, 31)),
                   param("b", random_matrix(1, 3, 32))}));
  ODM_EXPECT_GRADIENTS(  // lazy input, constant weight, batch 1
      [](Graph<double>& g, const V& v) { return g.let(linear(tanh(v[0]) * 2.0, v[1], v[2])); },
      (std::vector{param("x", random_matrix(1, 6, 33)), constant("W", random_matrix(7, 6, 34)),
                   param("b", random_matrix(1, 7, 35))}));
}

TEST(Linear, EqualsMatmulPlusBroadcastAndChecksShapes) {
  Graph<double> g;
  auto x = g.input(4, 3);
  Param<double> w(2, 3), b(1, 2);
  x.assign(random_matrix(4, 3, 36));
  w.assign(random_matrix(2, 3, 37));
  b.assign(random_matrix(1, 2, 38));
  auto fused = g.let(linear(x, w, b));
  auto plain = g.let(matmul(x, transpose(w)) + broadcast_rows(b, 4));
  g.forward();
  EXPECT_LT((fused.value() - plain.value()).cwiseAbs().maxCoeff(), 1e-14);
  Param<double> wrong_w(2, 4), wrong_b(1, 3);
  EXPECT_THROW((void)linear(x, wrong_w, b), ShapeError);
  EXPECT_THROW((void)linear(x, w, wrong_b), ShapeError);
}

}  // namespace
}  // namespace odm::ad
