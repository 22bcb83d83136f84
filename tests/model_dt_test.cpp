// The Decision Transformer in double: its loss's gradient against central differences for every
// parameter of a tiny model (dropout on, with the masks held fixed; padding in one window), the
// causal structure (an action never sees its own or later actions, a padded step changes
// nothing), the LinearWarmup schedule, and the errors for bad input (sizes, NaN target returns,
// another body's dataset); the trainer's shards: two ranks (threads, support/thread_communicator.hpp)
// end bit-equal to one process of the same shards.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "odm/env/planar_reacher.hpp"
#include "odm/model/decision_transformer.hpp"
#include "odm/offline/dt_trainer.hpp"
#include "odm/rl/dt_agent.hpp"
#include "support/error_of.hpp"
#include "support/thread_communicator.hpp"

namespace {

using namespace odm;
using test::error_of;

model::DtConfig tiny() {
  model::DtConfig c;
  c.state_dim = 11, c.act_dim = 2, c.context = 3, c.width = 8, c.layers = 2, c.max_timestep = 6, c.dropout = 0.2;
  return c;
}

// Fills a graph's inputs with random values; window 1 starts one step late (padding at its front).
void fill(model::DtGraph<double>& G, std::mt19937_64& rng, Index max_t) {
  std::normal_distribution<double> n;
  for (auto* v : {&G.states, &G.actions, &G.returns_to_go})
    for (Index i = 0; i < v->value().size(); ++i) v->value().data()[i] = n(rng);
  if (G.target_actions)
    for (Index i = 0; i < G.target_actions->value().size(); ++i)
      G.target_actions->value().data()[i] = 0.8 * std::tanh(n(rng));
  const Index K = G.context();
  for (Index b = 0; b < G.batch(); ++b)
    for (Index t = 0; t < K; ++t) {
      G.valid.mutable_data()[b * K + t] = !(b == 1 && t == 0);
      G.timesteps.mutable_data()[b * K + t] = (b + t) % max_t;
    }
  G.masks_from_valid();
}

TEST(DecisionTransformer, LossGradientMatchesCentralDifferences) {
  std::mt19937_64 rng(3);
  model::DecisionTransformer<double> m(tiny());
  m.reset(rng);
  // LayerNorm gains away from 1 and the transformer's matrices larger than GPT-2's 0.02, so
  // every path carries a gradient well above the differences' noise.
  std::normal_distribution<double> n;
  for (auto& p : nn::parameters<double>(m))
    for (Index i = 0; i < p.size(); ++i) p.slot->value[i] += 0.3 * n(rng);
  model::DtGraph<double> G(m, 2, model::DtGraphMode::training);
  ASSERT_EQ(G.dropout_masks.size(), 1u + 2u * 2u);  // after embed_ln, and both residuals per block
  fill(G, rng, 6);
  nn::Dropout<double> drop(0.2, 5);
  for (const auto& mask : G.dropout_masks) drop.sample(mask);
  G.g.forward();
  G.g.backward(*G.loss);
  auto loss = [&] {
    G.g.forward();
    return G.loss->value()(0, 0);
  };
  const double eps = 1e-6;
  Index checked = 0, nonzero = 0;
  for (auto& p : nn::parameters<double>(m)) {
    const std::vector<double> grad(p.slot->grad, p.slot->grad + p.size());
    for (Index i = 0; i < p.size(); ++i) {
      double& w = p.slot->value[i];
      const double w0 = w;
      w = w0 + eps;
      const double up = loss();
      w = w0 - eps;
      const double down = loss();
      w = w0;
      const double numeric = (up - down) / (2 * eps);
      ASSERT_NEAR(grad[std::size_t(i)], numeric, 1e-6 + 1e-4 * std::abs(numeric)) << p.name << " entry " << i;
      ++checked;
      nonzero += std::abs(numeric) > 1e-8;
    }
  }
  EXPECT_EQ(checked, nn::count_parameters(m));
  // Rows of timesteps no window uses have no gradient; everything else should.
  EXPECT_GT(nonzero, checked * 8 / 10);
}

TEST(DecisionTransformer, ActionsSeeNeitherTheirOwnNorLaterActionsAndPaddingIsInvisible) {
  std::mt19937_64 rng(4);
  model::DtConfig c = tiny();
  c.dropout = 0;
  model::DecisionTransformer<double> m(c);
  m.reset(rng);
  model::DtGraph<double> G(m, 2, model::DtGraphMode::acting);
  fill(G, rng, 6);
  G.g.forward();
  const RowMatrix<double> before = G.action_pred.value();
  const Index K = c.context;
  G.actions.value().row(K - 1).setConstant(7.0);  // window 0's last action: predicted, never seen
  G.actions.value().row(K + 0).setConstant(-5.0); // window 1's padded step: all of it hidden
  G.states.value().row(K + 0).setConstant(9.0);
  G.returns_to_go.value()(K + 0, 0) = 3.0;
  G.g.forward();
  const RowMatrix<double> after = G.action_pred.value();
  for (Index r = 0; r < 2 * K; ++r) {
    if (r != K + 0) {
      EXPECT_LT((before.row(r) - after.row(r)).cwiseAbs().maxCoeff(), 1e-12) << "row " << r;
    }
  }
  G.actions.value().row(0).setConstant(2.0);  // window 0's first action: seen by its later steps
  G.g.forward();
  EXPECT_LT((before.row(0) - G.action_pred.value().row(0)).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_GT((before.row(1) - G.action_pred.value().row(1)).cwiseAbs().maxCoeff(), 1e-6);
}

TEST(DecisionTransformer, NamesFollowTheDtCode) {
  model::DecisionTransformer<double> m(tiny());
  std::vector<std::string> names;
  for (auto& p : nn::parameters<double>(m)) names.push_back(p.name);
  ASSERT_GE(names.size(), 8u);
  EXPECT_EQ(names[0], "embed_timestep.weight");
  EXPECT_EQ(names[1], "embed_return.weight");
  EXPECT_EQ(names[7], "embed_ln.weight");
  EXPECT_EQ(names[9], "transformer.blocks.0.ln1.weight");
  EXPECT_EQ(names.back(), "predict_action.bias");
}

TEST(LinearWarmup, RisesAsTheDtCodesLambdaLr) {
  const optim::LinearWarmup s{1e-4, 4};
  EXPECT_DOUBLE_EQ(s(0), 0.25e-4);
  EXPECT_DOUBLE_EQ(s(2), 0.75e-4);
  EXPECT_DOUBLE_EQ(s(3), 1e-4);
  EXPECT_DOUBLE_EQ(s(100), 1e-4);
}

env::Morphology reacher(int links) {
  env::PlanarReacherConfig c;
  c.links = links;
  return env::PlanarReacher(c).morphology();
}

TEST(DecisionTransformer, BadInputIsNamed) {
  model::DtConfig c = tiny();
  c.context = 0;
  EXPECT_NE(error_of<ValueError>([&] { model::DecisionTransformer<double> m(c); }).find("context is 0"),
            std::string::npos);
  c = tiny();
  c.dropout = 1.0;
  EXPECT_NE(error_of<ValueError>([&] { model::DecisionTransformer<double> m(c); }).find("dropout is 1"),
            std::string::npos);

  model::DecisionTransformer<double> m(tiny());
  const env::Morphology good = reacher(2), other = reacher(3);
  const Eigen::VectorXd mean = Eigen::VectorXd::Zero(11), std_ = Eigen::VectorXd::Ones(11);
  const std::string nan = error_of<ValueError>([&] {
    rl::DtAgent<double> a(m, good, mean, std_, std::nan(""), 1e-3, 2);
  });
  EXPECT_NE(nan.find("the target return is nan"), std::string::npos) << nan;
  const std::string wrong = error_of<ValueError>([&] { rl::DtAgent<double> a(m, other, mean, std_, 10, 1e-3, 2); });
  EXPECT_NE(wrong.find("body 'planar_reacher3' has n_s, n_a = 14, 3; the model was trained for 11, 2"), std::string::npos) << wrong;

  data::Dataset d;
  d.body = other;
  d.resize(10);
  d.observations.setZero(), d.next_observations.setZero(), d.actions.setZero(), d.rewards.setZero();
  d.timeouts[9] = 1;
  d.finish();
  const std::string ds = error_of<ValueError>([&] { offline::DtTrainer<double> t(m, d, {}); });
  EXPECT_NE(ds.find("dataset of body 'planar_reacher3' has n_s, n_a = 14, 3; the model has 11, 2"), std::string::npos) << ds;
  offline::DtTrainerConfig bad;
  bad.return_scale = 0;
  d.body = good;
  EXPECT_NE(error_of<ValueError>([&] { offline::DtTrainer<double> t(m, d, bad); }).find("return_scale is 0"),
            std::string::npos);
}

// A small random reacher dataset: 6 episodes of 9 steps, finished (statistics).
data::Dataset random_reacher_data() {
  data::Dataset d;
  d.body = reacher(2);
  d.resize(54);
  std::mt19937_64 rng(5);
  std::normal_distribution<float> n;
  for (auto* m : {&d.observations, &d.next_observations, &d.actions})
    for (Index i = 0; i < m->size(); ++i) m->data()[i] = n(rng);
  for (Index i = 0; i < d.rewards.size(); ++i) d.rewards[i] = n(rng);
  for (std::size_t e = 0; e < 6; ++e) d.timeouts[e * 9 + 8] = 1;
  d.finish();
  return d;
}

// The parameters after `steps` updates of a tiny model from one seed.
std::vector<double> trained(const data::Dataset& d, offline::DtTrainerConfig tc, int steps,
                            dist::Communicator& comm = dist::single_process()) {
  model::DtConfig c = tiny();
  c.max_timestep = 12;
  model::DecisionTransformer<double> m(c);
  std::mt19937_64 init(3);
  m.reset(init);
  offline::DtTrainer<double> t(m, d, tc, comm);
  for (int k = 0; k < steps; ++k) t.step();
  std::vector<double> out;
  for (const auto& p : nn::parameters<double>(m)) out.insert(out.end(), p.slot->value, p.slot->value + p.size());
  return out;
}

TEST(DtTrainer, TwoRanksEqualOneProcessOfTwoShards) {
  const data::Dataset d = random_reacher_data();
  offline::DtTrainerConfig tc;
  tc.batch = 8, tc.warmup = 2, tc.lr = 1e-2, tc.shards = 2;
  const std::vector<double> one = trained(d, tc, 5);
  std::vector<std::vector<double>> ranks(2);
  test::ThreadRanks threads(2);
  threads.run([&](dist::Communicator& comm) { ranks[std::size_t(comm.rank())] = trained(d, tc, 5, comm); });
  EXPECT_EQ(ranks[0], ranks[1]) << "the replicas drifted apart";
  EXPECT_EQ(ranks[0], one) << "2 ranks of 1 shard are not 1 process of 2 shards";
  tc.shards = 1;  // another split draws other windows: the check can fail
  EXPECT_NE(trained(d, tc, 5), one);
}

TEST(DtTrainer, ShardsThatDoNotSplitAreRefused) {
  const data::Dataset d = random_reacher_data();
  offline::DtTrainerConfig tc;
  tc.batch = 8, tc.shards = 3;
  EXPECT_NE(error_of<ValueError>([&] { trained(d, tc, 0); }).find("shards 3 must divide the batch (8 windows)"),
            std::string::npos);
  tc.shards = 1;
  test::ThreadRanks threads(2);
  std::string why;
  try {
    threads.run([&](dist::Communicator& comm) { trained(d, tc, 0, comm); });
  } catch (const ValueError& e) {
    why = e.what();
  }
  EXPECT_NE(why.find("shards 1 do not split over 2 ranks"), std::string::npos) << why;
}

}  // namespace
