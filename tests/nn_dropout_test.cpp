// Dropout (include/odm/nn/dropout.hpp): the gradient through a fixed mask in double, inverted
// scaling and the drop rate against their definitions, eval mode, seeding, resume of the RNG,
// bad p, and no allocation per sample.
#include "support/allocation_counter.hpp"  // first: replaces the allocators

#include "odm/nn/dropout.hpp"
#include "odm/nn/linear.hpp"
#include "support/error_of.hpp"
#include "support/test_support.hpp"

namespace odm::nn {
namespace {
using ad::Graph;
using ad::Var;
using V = std::vector<Var<double>>;

TEST(Dropout, GradientThroughAFixedMask) {
  std::mt19937_64 rng(3);
  Linear<double> fc(5, 4);
  fc.reset(rng);
  Dropout<double> drop(0.4, 11);
  std::vector<ad::Slot<double>*> params;
  for (auto& p : parameters<double>(fc)) p.slot->name = p.name, params.push_back(p.slot);
  Eigen::MatrixXd used;
  const auto r = ad::check_gradients(
      [&](Graph<double>& g, const V& v) {
        auto m = drop.mask(g, 6, 4);
        drop.sample(m);  // drawn once: the check's repeated forwards see the same mask
        used = m.value().cast<double>();
        return g.let(drop(fc(v[0]), m));
      },
      {ad::input("x", test::random_matrix(6, 5, 2))}, params);
  EXPECT_TRUE(r.ok) << r.message;
  // The mask is a real one: some entries dropped, the rest 1 / (1 - p).
  EXPECT_GT((used.array() == 0).count(), 0);
  EXPECT_GT((used.array() != 0).count(), 0);
  for (Index i = 0; i < used.size(); ++i) {
    if (used.data()[i] != 0) {
      EXPECT_DOUBLE_EQ(used.data()[i], 1.0 / 0.6);
    }
  }
}

TEST(Dropout, DropsAtRatePAndKeepsTheMean) {
  Graph<double> g;
  Dropout<double> drop(0.25, 5);
  auto x = g.input(400, 500);
  x.value().setConstant(3.0);
  auto m = drop.mask(g, 400, 500);
  auto y = g.let(drop(x, m));
  drop.sample(m);
  g.forward();
  const auto out = y.value().array();
  const double dropped = double((out == 0).count()) / double(out.size());
  // 200,000 Bernoulli(0.25) draws: the rate within 5 standard errors (0.001 each).
  EXPECT_NEAR(dropped, 0.25, 0.005);
  EXPECT_NEAR(out.mean(), 3.0, 5 * 3.0 * std::sqrt(0.25 / 0.75 / 200000.0));
  EXPECT_TRUE(((out == 0) || (out == 4.0)).all());  // 3 / (1 - 0.25)
}

TEST(Dropout, EvalModeAndZeroPAreTheIdentity) {
  Graph<float> g;
  auto x = g.input(7, 3);
  x.assign(test::random_matrix(7, 3, 9));
  Dropout<float> drop(0.5, 1);
  auto m = drop.mask(g, 7, 3);
  auto y = g.let(drop(x, m));
  drop.eval();
  EXPECT_FALSE(drop.training());
  drop.sample(m);
  g.forward();
  EXPECT_EQ(y.value(), x.value());
  Dropout<float> none(0.0, 1);
  drop.train();
  none.sample(m);
  g.forward();
  EXPECT_EQ(y.value(), x.value());
}

TEST(Dropout, SameSeedSameMasksAndTheRngResumes) {
  Graph<double> g;
  Dropout<double> a(0.3, 42), b(0.3, 42), c(0.3, 43);
  auto ma = a.mask(g, 10, 10), mb = b.mask(g, 10, 10), mc = c.mask(g, 10, 10);
  a.sample(ma), b.sample(mb), c.sample(mc);
  EXPECT_EQ(ma.value(), mb.value());
  EXPECT_NE(ma.value(), mc.value());
  io::StateWriter w;
  a.save_state(w, "drop");
  a.sample(ma);
  const Eigen::MatrixXd next = ma.value();
  auto r = io::StateReader::from_text(w.text(), "test");
  b.load_state(r, "drop");
  b.sample(mb);
  EXPECT_EQ(mb.value(), next);
}

TEST(Dropout, RefusesPOutsideZeroToOne) {
  for (double p : {-0.1, 1.0, 2.0, std::nan("")})
    EXPECT_NE(test::error_of<ValueError>([&] { Dropout<float> d(p); }).find("must lie in [0, 1)"),
              std::string::npos) << p;
}

TEST(Dropout, SamplingAllocatesNothing) {
  Graph<float> g;
  Dropout<float> drop(0.1, 2);
  auto m = drop.mask(g, 64, 128);
  drop.sample(m);
  test::AllocationWindow window;
  for (int i = 0; i < 10; ++i) drop.sample(m);
  EXPECT_EQ(window.count(), 0);
}

}  // namespace
}  // namespace odm::nn
