// The environment contract: Morphology::validate names each inconsistency, flatten follows the
// layout, the action grid round-trips, check_action refuses bad actions, and the concept checks.
#include <gtest/gtest.h>

#include "support/error_of.hpp"

#include <functional>
#include <limits>
#include <string>

#include "odm/env/environment.hpp"
#include "odm/env/planar_reacher.hpp"

namespace odm::env {
namespace {

// A small hand-made body: 3 joints (a root with two children), n 2, m 2, x 1; joint 2 lacks
// feature 1 and joint 0 has no actuators.
Morphology tree_body() {
  using S = FlatObsEntry::Source;
  Morphology m;
  m.name = "tree";
  m.joints = 3;
  m.obs_per_joint = 2;
  m.act_per_joint = 2;
  m.extero = 1;
  m.obs_mask.setConstant(3, 2, true);
  m.obs_mask(2, 1) = false;
  m.act_mask.setConstant(3, 2, true);
  m.act_mask.row(0).setConstant(false);
  m.parent = {-1, 0, 0};
  m.joint_names = {"root", "left", "right"};
  m.flat_action = {{1, 0}, {1, 1}, {2, 1}, {2, 0}};
  m.flat_obs = {{S::extero, -1, 0}, {S::joint, 0, 0}, {S::joint, 1, 0}, {S::joint, 2, 0},
                {S::joint, 0, 1},   {S::joint, 1, 1}};
  m.action_low = Eigen::VectorXd::Constant(4, -1.0);
  m.action_high = Eigen::VectorXd::Constant(4, 2.0);
  return m;
}

std::string invalid(const std::function<void(Morphology&)>& breaks) {
  Morphology m = tree_body();
  breaks(m);
  return test::error_of<ValueError>([&] { m.validate(); });
}

TEST(Morphology, AValidBodyPasses) {
  EXPECT_NO_THROW(tree_body().validate());
  EXPECT_EQ(tree_body().flat_obs_size(), 6);
  EXPECT_EQ(tree_body().flat_action_size(), 4);
}

TEST(Morphology, ValidateNamesEachInconsistency) {
  struct Case {
    std::function<void(Morphology&)> breaks;
    std::string message;
  };
  const std::vector<Case> cases = {
      {[](Morphology& m) { m.joints = 0; }, "K must be positive"},
      {[](Morphology& m) { m.extero = -1; }, "n, m, x non-negative"},
      {[](Morphology& m) { m.obs_mask.setConstant(3, 3, true); },
       "obs_mask is 3x3, expected K x n = 3x2"},
      {[](Morphology& m) { m.act_mask.setConstant(2, 2, true); },
       "act_mask is 2x2, expected K x m = 3x2"},
      {[](Morphology& m) { m.parent.pop_back(); }, "parent must have K entries"},
      {[](Morphology& m) { m.joint_names.push_back("extra"); }, "joint_names must have K entries"},
      {[](Morphology& m) { m.parent[2] = 2; }, "joint 2 has parent 2"},
      {[](Morphology& m) { m.parent[1] = 3; }, "joint 1 has parent 3"},
      {[](Morphology& m) { m.parent[1] = -2; }, "joint 1 has parent -2"},
      {[](Morphology& m) { m.parent = {1, 2, 0}; }, "the parents of joint 0 form a cycle"},
      {[](Morphology& m) { m.flat_action[0] = {0, 0}; },
       "flat action entry (0, 0) is not an unmasked action cell"},
      {[](Morphology& m) { m.flat_action[0] = {1, 2}; },
       "flat action entry (1, 2) is not an unmasked action cell"},
      {[](Morphology& m) { m.flat_action[1] = {1, 0}; }, "flat action entry (1, 0) appears twice"},
      {[](Morphology& m) { m.flat_action.pop_back(); },
       "flat action layout has 3 entries but act_mask has 4 present cells"},
      {[](Morphology& m) { m.flat_obs[3].feature = 1; },
       "flat observation entry points outside the present cells"},
      {[](Morphology& m) { m.flat_obs[0].feature = 1; },
       "flat observation entry points outside the present cells"},
      {[](Morphology& m) { m.flat_obs[1].joint = 3; },
       "flat observation entry points outside the present cells"},
      {[](Morphology& m) { m.action_high.resize(3); }, "action bounds must have n_a entries"},
      {[](Morphology& m) { m.action_low[2] = 3; }, "action bound 2 has low > high or NaN"},
      {[](Morphology& m) { m.action_low[1] = std::numeric_limits<double>::quiet_NaN(); },
       "action bound 1 has low > high or NaN"},
  };
  for (const Case& c : cases) {
    const std::string got = invalid(c.breaks);
    EXPECT_NE(got.find("Morphology 'tree': "), std::string::npos) << got;
    EXPECT_NE(got.find(c.message), std::string::npos) << "expected '" << c.message << "', got '"
                                                      << got << "'";
  }
}

TEST(Morphology, FlattenFollowsTheLayout) {
  const Morphology m = tree_body();
  Observation o;
  o.resize(m);
  EXPECT_EQ(o.joints.rows(), 3);
  EXPECT_EQ(o.joints.cols(), 2);
  EXPECT_EQ(o.extero.size(), 1);
  EXPECT_EQ(o.flat.size(), 6);
  o.joints << 1, 2, 3, 4, 5, 0;
  o.extero << 9;
  o.flatten(m);
  Eigen::VectorXd expected(6);
  expected << 9, 1, 3, 5, 2, 4;
  EXPECT_EQ(o.flat, expected);
}

TEST(Morphology, ActionGridRoundTrips) {
  const Morphology m = tree_body();
  Eigen::VectorXd flat(4);
  flat << 0.1, 0.2, 0.3, 0.4;
  RowMatrix<double> grid;
  action_to_grid(m, flat, grid);
  RowMatrix<double> expected(3, 2);
  expected << 0, 0, 0.1, 0.2, 0.4, 0.3;  // joint 0 is unactuated: zeros
  EXPECT_EQ(grid, expected);
  Eigen::VectorXd back;
  grid_to_action(m, grid, back);
  EXPECT_EQ(back, flat);

  EXPECT_THROW(action_to_grid(m, Eigen::VectorXd::Zero(3), grid), ShapeError);
  EXPECT_THROW(grid_to_action(m, RowMatrix<double>::Zero(2, 2), back), ShapeError);
  try {
    action_to_grid(m, Eigen::VectorXd::Zero(5), grid);
  } catch (const ShapeError& e) {
    EXPECT_NE(std::string(e.what()).find("action has 5 entries, body 'tree' takes 4"),
              std::string::npos)
        << e.what();
  }
}

TEST(Morphology, CheckActionRefusesWrongSizeNanAndInfinity) {
  const Morphology m = tree_body();
  const std::vector<double> good{0, 1, -1, 0.5};
  EXPECT_NO_THROW(check_action(m, good));
  const std::vector<double> short_action{0, 1, -1};
  EXPECT_THROW(check_action(m, short_action), ShapeError);
  for (double bad : {std::numeric_limits<double>::quiet_NaN(),
                     std::numeric_limits<double>::infinity(),
                     -std::numeric_limits<double>::infinity()}) {
    std::vector<double> a = good;
    a[2] = bad;
    try {
      check_action(m, a);
      ADD_FAILURE() << "accepted " << bad;
    } catch (const ValueError& e) {
      EXPECT_NE(std::string(e.what()).find("action[2] of body 'tree'"), std::string::npos)
          << e.what();
    }
  }
  // Out-of-bounds but finite actions are the wrappers' business (ClipAction), not refused here.
  const std::vector<double> large{5, -5, 5, -5};
  EXPECT_NO_THROW(check_action(m, large));
}

TEST(Morphology, SameMorphologyComparesTheLayoutNotTheName) {
  Morphology a = tree_body(), b = tree_body();
  b.name = "another";
  EXPECT_TRUE(same_morphology(a, b));
  b.act_mask(1, 0) = false;
  EXPECT_FALSE(same_morphology(a, b));
  b = tree_body();
  b.obs_mask.resize(2, 2);
  EXPECT_FALSE(same_morphology(a, b));  // different shapes compare unequal, no assertion
  b = tree_body();
  b.action_high[0] = 1;
  EXPECT_FALSE(same_morphology(a, b));
}

struct NoStep {
  Morphology m;
  Observation o;
  const Morphology& morphology() const { return m; }
  const Observation& reset(std::uint64_t) { return o; }
};
struct WrongReturn {  // step returns by value: would copy buffers every step
  Morphology m;
  Observation o;
  const Morphology& morphology() const { return m; }
  const Observation& reset(std::uint64_t) { return o; }
  Step step(std::span<const double>) { return {}; }
};

TEST(EnvironmentConcept, AcceptsTheBodyAndRejectsIncompleteTypes) {
  static_assert(Environment<PlanarReacher>);
  static_assert(HasMorphology<NoStep> && HasReset<NoStep> && !HasStep<NoStep>);
  static_assert(!Environment<WrongReturn>);
  static_assert(!Environment<int>);
  SUCCEED();
}

}  // namespace
}  // namespace odm::env
