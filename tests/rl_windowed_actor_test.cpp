// WindowedActor (rl/windowed_actor.hpp): acting with context windows outside a rollout. A
// counting environment names (episode, step, last executed action) in its observation, so every
// window the policy is handed is checked against what must be in it; rl::evaluate runs the ODM
// policy with it; steady acting allocates nothing.
#include "support/allocation_counter.hpp"  // first: replaces the allocators

#include <gtest/gtest.h>

#include <span>

#include "odm/env/planar_reacher.hpp"
#include "odm/env/time_limit.hpp"
#include "odm/env/vector_env.hpp"
#include "odm/rl/evaluate.hpp"
#include "odm/rl/odm_actor_critic.hpp"
#include "odm/rl/windowed_actor.hpp"
#include "support/model_fixture.hpp"
#include "support/rl_bodies.hpp"

namespace odm::rl {
namespace {

using Reacher = env::TimeLimit<env::PlanarReacher>;  // as its unity batch's other files spell it

// Copy i's episodes last 2 + i steps. Observation: episode, step in episode, last action.
class Counter {
 public:
  explicit Counter(Index copy) : m_(test::flat_morphology("counter", 3, 1, -0.5, 0.5)), length_(2 + copy) {
    obs_.resize(m_), step_.observation.resize(m_);
  }
  const env::Morphology& morphology() const { return m_; }
  const env::Observation& reset(std::uint64_t) {
    ++episode_, t_ = 0, last_ = 0;
    write(obs_);
    return obs_;
  }
  const env::Step& step(std::span<const double> a) {
    ++t_, last_ = a[0];
    step_.reward = 0;
    step_.terminated = t_ == length_;
    step_.truncated = false;
    write(step_.observation);
    return step_;
  }

 private:
  void write(env::Observation& o) const {
    o.joints << double(episode_), double(t_), last_;
    o.flatten(m_);
  }
  env::Morphology m_;
  Index length_, episode_ = 0, t_ = 0;
  double last_ = 0;
  env::Observation obs_;
  env::Step step_;
};

// A policy of context 3 whose mean is 0.3 (t + 1) - 0.4 of the current step (so some actions
// are clipped to +-0.5), and which records every window it is handed.
struct Spy {
  using Scalar = double;
  struct Network {
    PolicyHeads<double> heads;
  };
  env::Morphology m = test::flat_morphology("counter", 3, 1, -0.5, 0.5);
  ad::Param<double> log_std{1, 1, "log_std"};
  std::vector<RowMatrix<double>> flat, previous;
  std::vector<RowMatrix<bool>> valid;
  Network build(ad::Graph<double>& g, Index rows) {
    Network n;
    n.heads.mean = g.input(rows, 1);
    n.heads.value = g.input(rows, 1);
    n.heads.log_std = log_std.var();
    return n;
  }
  void set_observations(Network& n, const ObservationBatch<double>& b) {
    flat.emplace_back(b.flat), previous.emplace_back(b.previous_actions), valid.emplace_back(b.valid);
    for (Index i = 0; i < b.rows(); ++i)
      n.heads.mean.value()(i, 0) = 0.3 * (b.flat(i * 3 + 2, 1) + 1) - 0.4;
  }
  std::vector<nn::NamedParam<double>> parameters() { return nn::parameters<double>(*this); }
  const env::Morphology& morphology() const { return m; }
  Index context_length() const { return 3; }
  template <class F>
  void visit(F&& f) {
    f("log_std", log_std);
  }
};
static_assert(ActorCritic<Spy>);

TEST(WindowedActor, WindowsHoldTheEpisodesLastStepsAndExecutedActions) {
  env::VectorEnv<Counter> venv([](Index i) { return Counter(i); }, 3, 1);
  Spy spy;
  WindowedActor<Spy> actor(spy, 3);
  const EvaluationResult r = evaluate(venv, actor, 9, 1, /*deterministic=*/true);
  EXPECT_EQ(r.episodes, 9);
  ASSERT_GT(spy.flat.size(), 5u);
  Index checked_actions = 0;
  for (std::size_t k = 0; k < spy.flat.size(); ++k)
    for (Index i = 0; i < 3; ++i) {
      const auto& f = spy.flat[k];
      const double episode = f(i * 3 + 2, 0), t = f(i * 3 + 2, 1);
      for (Index h = 0; h < 3; ++h) {
        const double t_h = t - double(2 - h);
        const bool valid = t_h >= 0;
        ASSERT_EQ(spy.valid[k](i, h), valid) << "call " << k << " copy " << i << " step " << h;
        if (!valid) {
          EXPECT_TRUE(f.row(i * 3 + h).isZero()) << "an invalid step holds data";
          EXPECT_EQ(spy.previous[k](i * 3 + h, 0), 0.0);
          continue;
        }
        EXPECT_EQ(f(i * 3 + h, 0), episode) << "another episode's step in the window";
        EXPECT_EQ(f(i * 3 + h, 1), t_h);
        // Previous action: the action executed before step h, inside the window and episode.
        const double want = h > 0 && t_h > 0 ? f(i * 3 + h, 2) : 0.0;
        EXPECT_EQ(spy.previous[k](i * 3 + h, 0), want) << "call " << k << " copy " << i << " step " << h;
        checked_actions += want != 0.0;
      }
    }
  EXPECT_GT(checked_actions, 10);
}

TEST(WindowedActor, EvaluatesTheOdmPolicyAndSteadyActingAllocatesNothing) {
  env::VectorEnv<Reacher> venv([](Index) { return Reacher(env::PlanarReacher{}, 10); }, 4, 1);
  const env::Morphology& m = venv.morphology();
  model::ModelConfig c = test::tiny_config();
  c.width = 8;
  model::OdmModel<float> odm(c, {model::family_of(m, m.name)});
  std::mt19937_64 init(1);
  odm.reset(init);
  OdmActorCritic<float> policy(odm, m.name, m);
  WindowedActor<OdmActorCritic<float>> actor(policy, 4);
  const EvaluationResult r = evaluate(venv, actor, 4, 2, true);
  EXPECT_EQ(r.episodes, 4);
  EXPECT_DOUBLE_EQ(r.mean_length, 10.0);
  std::mt19937_64 rng(3);
  RowMatrix<double> actions;
  actor.act(venv.flat_observations(), rng, false, actions);
  test::AllocationWindow window;
  for (int i = 0; i < 3; ++i) {
    actor.act(venv.flat_observations(), rng, false, actions);
    clip_to_bounds(m, actions);
    venv.step(actions);
  }
  EXPECT_EQ(window.count(), 0) << "largest " << window.largest();
}

}  // namespace
}  // namespace odm::rl
