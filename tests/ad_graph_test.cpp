// The graph's life cycle: statement order, shared values, accumulation modes, frozen
// parameters, dead branches, and the errors it raises for misuse.
#include "support/test_support.hpp"

namespace odm::ad {
namespace {
using test::random_matrix;
using V = std::vector<Var<double>>;

TEST(Graph, SharedIntermediateGathersEveryConsumer) {
  // h feeds three statements; its adjoint must be complete before it propagates.
  ODM_EXPECT_GRADIENTS(
      [](Graph<double>& g, const V& v) {
        auto h = g.let(tanh(matmul(v[0], v[1])));
        auto a = g.let(mul(h, h));
        auto b = g.let(sigmoid(h) * 3.0);
        return g.let(concat_cols(a + b, h));
      },
      (std::vector{input("x", random_matrix(3, 4, 1)), param("W", random_matrix(4, 2, 2))}));
}

TEST(Graph, ForwardRecomputesFromNewInputs) {
  Graph<float> g;
  auto x = g.input(1, 2);
  auto y = g.let(sum(square(x)));
  x.assign(Eigen::RowVector2f(1, 2));
  g.forward();
  EXPECT_EQ(y.value()(0, 0), 5.0f);
  x.assign(Eigen::RowVector2f(3, 0));
  g.forward();
  EXPECT_EQ(y.value()(0, 0), 9.0f);
}

TEST(Graph, ParameterGradientsOverwriteUnlessAccumulating) {
  Graph<double> g;
  Param<double> w(1, 1);
  w.value()(0, 0) = 3.0;
  auto x = g.input(1, 1);
  x.value()(0, 0) = 2.0;
  auto y = g.let(sum(mul(w, x)));
  g.forward();
  g.backward(y);
  g.backward(y);
  EXPECT_EQ(w.grad()(0, 0), 2.0);  // overwritten, as the optimizer expects
  g.backward(y, BackwardOptions{.accumulate_params = true});
  EXPECT_EQ(w.grad()(0, 0), 4.0);  // micro-batch accumulation on request
}

TEST(Graph, FrozenParameterGetsNothingAndCostsNothing) {
  Graph<double> g;
  Param<double> a(2, 2), b(2, 2);
  a.assign(random_matrix(2, 2, 3));
  b.assign(random_matrix(2, 2, 4));
  auto y = g.let(sum(matmul(a, b)));
  b.set_frozen(true);
  b.grad().setConstant(42.0);
  g.forward();
  g.backward(y);
  EXPECT_TRUE((b.grad().array() == 42.0).all());
  EXPECT_TRUE(a.grad().allFinite());
  b.set_frozen(false);  // unfreezing takes effect on the next pass
  g.backward(y);
  EXPECT_TRUE(b.grad().isApprox(a.value().transpose() * Eigen::Matrix2d::Ones()));
}

TEST(Graph, UnreachedParameterHasZeroGradient) {
  Graph<double> g;
  Param<double> used(1, 1), unused(1, 1);
  unused.grad().setConstant(std::nan(""));
  auto side = g.let(unused * 2.0);  // a statement the loss does not depend on
  auto loss = g.let(sum(used * 3.0));
  g.forward();
  g.backward(loss);
  EXPECT_EQ(used.grad()(0, 0), 3.0);
  EXPECT_EQ(unused.grad()(0, 0), 0.0);
  (void)side;
}

TEST(Graph, BackwardFromAnEarlierStatement) {
  Graph<double> g;
  Param<double> w(1, 3);
  w.assign(random_matrix(1, 3, 5));
  auto first = g.let(sum(w));
  auto second = g.let(first * 10.0);
  g.forward();
  g.backward(first);
  EXPECT_EQ(w.grad(), Eigen::RowVector3d::Ones());
  (void)second;
}

TEST(Graph, MisuseIsReported) {
  Graph<double> g, other;
  auto x = g.input(2, 2);
  auto y = g.let(x * 2.0);
  EXPECT_THROW(g.backward(y), UsageError);  // not 1x1, no seed
  EXPECT_THROW(g.backward(y, Eigen::MatrixXd::Ones(2, 3)), ShapeError);
  EXPECT_THROW((void)other.let(y + 1.0), UsageError);  // a Var of another graph
  auto z = other.let(other.input(1, 1) * 1.0);
  EXPECT_THROW(g.backward(z), UsageError);
  EXPECT_THROW(x.assign(Eigen::MatrixXd::Zero(3, 2)), ShapeError);
  EXPECT_THROW((void)g.input(-1, 2), ShapeError);
  EXPECT_THROW((void)g.input(1, 1, GradMode::overwrite), UsageError);
  try {
    x.assign(Eigen::MatrixXd::Zero(2, 3));
  } catch (const ShapeError& e) {
    EXPECT_STREQ(e.what(), "odm::ad::Var: assigned value has the wrong shape (2x2 and 2x3)");
  }
}

TEST(Graph, NamedAssignErrorsNameTheValue) {
  Graph<float> g;
  auto obs = g.input(4, 17, GradMode::none, "observations");
  try {
    obs.assign(Eigen::MatrixXf::Zero(4, 11));
    FAIL();
  } catch (const ShapeError& e) {
    EXPECT_STREQ(e.what(), "observations: assigned value has the wrong shape (4x17 and 4x11)");
  }
}

TEST(Graph, NonFiniteValuesPropagateRatherThanHide) {
  Graph<double> g;
  auto x = g.input(1, 2);
  x.assign((Eigen::RowVectorXd(2) << std::nan(""), 1.0).finished());
  auto y = g.let(sum(tanh(x)));
  g.forward();
  EXPECT_TRUE(std::isnan(y.value()(0, 0)));
}


TEST(Graph, ForwardOnlyKeepsNoAdjointsAndRefusesBackward) {
  // The same statements in both modes: equal values; the forward-only graph reserves no adjoint
  // storage (under two thirds of the training graph's bytes here) and refuses what needs one.
  auto build = [](Graph<double>& g, Param<double>& w, Var<double>& x) {
    x = g.input(512, 256, GradMode::none, "x");  // 1 MiB a matrix: the arena's chunk size
    auto h = g.let(tanh(matmul(x, w)));
    return g.let(sum(square(h)));
  };
  Param<double> w(256, 256);
  w.value() = random_matrix(256, 256, 3);
  Graph<double> train, infer(GraphMode::forward_only);
  Var<double> xt, xi;
  auto lt = build(train, w, xt), li = build(infer, w, xi);
  xt.assign(random_matrix(512, 256, 4)), xi.assign(random_matrix(512, 256, 4));
  train.forward(), infer.forward();
  EXPECT_EQ(lt.value()(0, 0), li.value()(0, 0));
  EXPECT_TRUE(infer.forward_only());
  EXPECT_LT(double(infer.bytes_reserved()), 2.0 / 3.0 * double(train.bytes_reserved()));
  try {
    infer.backward(li);
    FAIL();
  } catch (const UsageError& e) {
    EXPECT_NE(std::string(e.what()).find("forward-only"), std::string::npos) << e.what();
  }
  try {
    infer.input(2, 2, GradMode::accumulate, "targets");
    FAIL();
  } catch (const UsageError& e) {
    EXPECT_NE(std::string(e.what()).find("input 'targets'"), std::string::npos) << e.what();
  }
}

TEST(Graph, ProfileHasOneEntryPerStatementWithItsShape) {
  Graph<double> g;
  auto x = g.input(8, 3);
  auto h = g.let(tanh(x), "h");
  auto y = g.let(sum(square(h)));
  x.assign(random_matrix(8, 3, 5));
  g.forward(), g.backward(y);
  const double unprofiled = y.value()(0, 0);
  g.enable_profile();
  for (int i = 0; i < 3; ++i) g.forward(), g.backward(y);
  EXPECT_EQ(y.value()(0, 0), unprofiled);  // timers change nothing computed
  ASSERT_EQ(g.profile().size(), g.statements());
  EXPECT_EQ(g.profile_passes(), 3);
  EXPECT_EQ(g.profile()[0].name, "h");
  EXPECT_EQ(g.profile()[0].rows, 8);
  EXPECT_EQ(g.profile()[0].cols, 3);
  EXPECT_EQ(g.profile()[1].rows, 1);
  for (const auto& p : g.profile()) EXPECT_GE(p.forward_seconds + p.backward_seconds, 0.0);
}
}  // namespace
}  // namespace odm::ad

namespace odm::ad {
namespace {

TEST(GraphData, RefilledAfterForwardDoesNotChangeBackward) {
  // An RL loop refills its batch data as soon as forward has run; backward must use what
  // forward used (the review found gather scattering to the new indices).
  Graph<double> g;
  Param<double> table(4, 2), ls(1, 2);
  table.assign(test::random_matrix(4, 2, 1));
  Indices idx = g.indices(2);
  idx.assign(Eigen::Array<Index, 2, 1>(0, 1));
  Mask keep = g.mask(1, 2);
  auto loss = g.let(sum(gather_rows(table, idx)) + sum(gaussian_entropy(ls, keep)));
  g.forward();
  idx.assign(Eigen::Array<Index, 2, 1>(3, 1000));  // out of range now, and different
  keep.assign(Eigen::Array<bool, 1, 2>(false, false));
  g.backward(loss);
  EXPECT_EQ(table.grad().row(0), Eigen::RowVector2d::Ones());
  EXPECT_EQ(table.grad().row(3), Eigen::RowVector2d::Zero());
  EXPECT_EQ(ls.grad(), Eigen::RowVector2d::Ones());  // both dimensions were kept in forward
}

TEST(GraphData, EntropyAcceptsTheMaskShapesTheOtherGaussianTermsAccept) {
  Graph<double> g;
  auto ls = g.input(4, 3);
  auto one_row = g.let(gaussian_entropy(ls, g.mask(1, 3)));
  auto two_rows = g.let(gaussian_entropy(ls, g.mask(2, 3)));
  EXPECT_EQ(one_row.rows(), 4);
  EXPECT_EQ(two_rows.rows(), 4);
  EXPECT_THROW((void)gaussian_entropy(ls, g.mask(3, 3)), ShapeError);
}

TEST(GraphData, EmptyHandlesAndForeignDataAreUsageErrors) {
  Graph<double> g, other;
  Param<double> empty;
  EXPECT_THROW((void)(empty + empty), UsageError);
  EXPECT_THROW(g.backward(Var<double>{}), UsageError);
  auto x = g.input(2, 2);
  EXPECT_THROW((void)g.let(softmax(x, other.mask(2, 2))), UsageError);
  EXPECT_THROW((void)g.let(gather_rows(x, other.indices(1))), UsageError);
  EXPECT_THROW((void)g.let(softmax(x, Mask())), ShapeError);  // an empty mask is 0x0
  EXPECT_THROW(g.indices(1).assign(Eigen::Array<double, 1, 1>(2.7)), ValueError);
}

TEST(GraphData, AFailedStatementRegistersNoParameter) {
  Graph<double> g, other;
  Param<double> p(1, 1), q(1, 1);
  p.grad().setConstant(7.0);
  auto foreign = other.input(1, 1);
  EXPECT_THROW((void)g.let(p + foreign), UsageError);
  auto loss = g.let(sum(q * 2.0));
  g.forward();
  g.backward(loss);
  EXPECT_EQ(p.grad()(0, 0), 7.0);  // not zeroed as "a parameter of this graph no gradient reached"
  EXPECT_EQ(q.grad()(0, 0), 2.0);
}

}  // namespace
}  // namespace odm::ad
