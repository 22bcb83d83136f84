// The forward-only acting network (model/acting_network.hpp): over N copies' episodes, with
// resets at different steps, its heads equal the full training-graph forward of the same
// windows (double: 1e-12; float, paper preset: float rounding); tokens re-encoded from scratch
// equal the incrementally cached ones bit for bit (what exact resume relies on); a window that
// does not continue the last one, or changed parameters, makes it re-encode; steady acting
// allocates nothing and the network is a small fraction of the training graph's memory.
#include "support/allocation_counter.hpp"  // first: replaces the allocators

#include <gtest/gtest.h>

#include <random>

#include "odm/model/acting_network.hpp"
#include "support/model_fixture.hpp"

namespace odm::model {
namespace {

// N copies' episodes: each step a fresh random observation grid (garbage in masked cells too)
// and previous action; copy i's episodes restart at the steps in `resets[i]`. Windows of T
// steps in ModelBatch layout, timesteps counting from the episode start.
template <class S>
struct Episodes {
  Index N, T, K, n, m, x;
  std::vector<std::vector<RowMatrix<S>>> obs, act, ext;  // [copy][step]
  std::vector<std::vector<Index>> start;                 // [copy][step]: its episode's first step
  RowMatrix<S> w_obs, w_ext, w_act;
  RowMatrix<bool> valid;
  RowMatrix<Index> timesteps;
  std::mt19937_64 rng{11};

  Episodes(const env::Morphology& mo, Index copies, Index window)
      : N(copies), T(window), K(mo.joints), n(mo.obs_per_joint), m(mo.act_per_joint),
        x(mo.extero), obs(copies), act(copies), ext(copies), start(copies) {
    w_obs.setZero(N * T * K, n), w_ext.setZero(N * T, x), w_act.setZero(N * T * K, m);
    valid.setConstant(N, T, false), timesteps.setZero(N, T);
  }
  RowMatrix<S> random(Index r, Index c) {
    std::uniform_real_distribution<double> u(-1, 1);
    RowMatrix<S> v(r, c);
    for (Index i = 0; i < v.size(); ++i) v.data()[i] = S(u(rng));
    return v;
  }
  // Appends step t to every copy (a reset where `reset(i)`), then fills the windows.
  template <class F>
  void step(F&& reset) {
    for (Index i = 0; i < N; ++i) {
      const Index t = Index(obs[i].size());
      obs[i].push_back(random(K, n)), ext[i].push_back(random(1, x)), act[i].push_back(random(K, m));
      start[i].push_back(t == 0 || reset(i, t) ? t : start[i][std::size_t(t - 1)]);
      for (Index h = 0; h < T; ++h) {
        const Index s = t - (T - 1 - h), r = i * T + h;
        const bool ok = s >= 0 && s >= start[i][std::size_t(t)];
        valid(i, h) = ok;
        timesteps(i, h) = ok ? s - start[i][std::size_t(t)] : 0;
        // Garbage outside the episode: the model must not read it.
        w_obs.middleRows(r * K, K) = ok ? obs[i][std::size_t(s)] : random(K, n);
        w_ext.row(r) = ok ? ext[i][std::size_t(s)].row(0) : random(1, x).row(0);
        w_act.middleRows(r * K, K) = ok ? act[i][std::size_t(s)] : random(K, m);
      }
    }
  }
  ModelBatch<S> view() const { return {w_obs, w_ext, w_act, valid, timesteps}; }
};

template <class S>
struct FullForward {
  ad::Graph<S> g;
  OdmNetwork<S> net;
  FullForward(const OdmModel<S>& model, const std::string& family, const env::Morphology& body,
              Index N)
      : net(model.build(g, family, body, N, model.window(), HeadRows::last_step)) {}
  void run(const OdmModel<S>& model, const ModelBatch<S>& in) {
    model.set_inputs(net, in);
    g.forward();
  }
};

template <class A, class B>
double max_rel(const A& a, const B& b) {
  return ((a.template cast<double>() - b.template cast<double>()).array().abs() /
          (1.0 + b.template cast<double>().array().abs()))
      .maxCoeff();
}

// N 3: both graphs run Enc_M as one pass over observations and actions; N 1: acting runs it as
// two (3 token rows each, under OdmModel::kOnePassMinRows), the full forward as one.
void equals_full_forward_in_double(ModelConfig config, Index N = 3) {
  const env::Morphology body = test::tiny_body();
  OdmModel<double> model(config, {family_of(body, "tiny")});
  std::mt19937_64 init(5);
  model.reset(init);
  nn::initialize(model, init, {{"bodies.tiny.log_std", nn::Init::uniform(0.5)}});
  const Index T = model.window();
  ActingNetwork<double> acting(model, "tiny", body, N);
  FullForward<double> full(model, "tiny", body, N);
  Episodes<double> ep(body, N, T);
  auto reset = [N](Index i, Index t) {
    return N == 1 ? t == 4 : (i == 1 && t == 4) || (i == 2 && (t == 2 || t == 3));
  };
  for (Index t = 0; t < 10; ++t) {
    ep.step(reset);
    acting.forward(ep.view());
    full.run(model, ep.view());
    EXPECT_LT(max_rel(acting.action_mean().value(), full.net.action_mean.value()), 1e-12) << "t " << t;
    EXPECT_LT(max_rel(acting.value().value(), full.net.value.value()), 1e-12) << "t " << t;
    EXPECT_EQ(acting.encoded_steps(), 1) << "t " << t;  // t = 0: only the current step is valid
  }
  // Changed parameters: the cache is stale until told, then everything is re-encoded.
  for (auto& p : nn::parameters<double>(model))
    Eigen::Map<Eigen::ArrayXd>(p.slot->value, p.size()) *= 1.01;
  acting.parameters_changed();
  ep.step(reset);
  acting.forward(ep.view());
  full.run(model, ep.view());
  EXPECT_EQ(acting.encoded_steps(), T);
  EXPECT_LT(max_rel(acting.action_mean().value(), full.net.action_mean.value()), 1e-12);
  EXPECT_LT(max_rel(acting.value().value(), full.net.value.value()), 1e-12);
}

TEST(ActingNetwork, EqualsTheFullForwardInDouble) { equals_full_forward_in_double(test::tiny_config()); }
TEST(ActingNetwork, EqualsTheFullForwardInDoubleStepTokens) {
  equals_full_forward_in_double(test::tiny_config(Layout::step_tokens));
}
TEST(ActingNetwork, EqualsTheFullForwardInDoubleOneCopy) {
  equals_full_forward_in_double(test::tiny_config(), 1);
}
TEST(ActingNetwork, EqualsTheFullForwardInDoubleWithoutPromptOrRefinement) {
  equals_full_forward_in_double(test::tiny_config(Layout::interleaved, false, false));
}

TEST(ActingNetwork, AWindowThatDoesNotContinueTheLastIsReencoded) {
  const env::Morphology body = test::tiny_body();
  OdmModel<double> model(test::tiny_config(), {family_of(body, "tiny")});
  std::mt19937_64 init(6);
  model.reset(init);
  const Index N = 2, T = model.window();
  ActingNetwork<double> acting(model, "tiny", body, N);
  FullForward<double> full(model, "tiny", body, N);
  Episodes<double> ep(body, N, T);
  auto never = [](Index, Index) { return false; };
  for (int t = 0; t < 5; ++t) ep.step(never), acting.forward(ep.view());
  ASSERT_EQ(acting.encoded_steps(), 1);
  // Copy 1's window now holds another history (a truncated episode's final window, say).
  ep.w_obs(T * 3 * 1 + 0, 0) += 0.5;  // copy 1, step 0, joint 0, feature 0 (a present cell)
  acting.forward(ep.view());
  full.run(model, ep.view());
  EXPECT_EQ(acting.encoded_steps(), T);
  EXPECT_LT(max_rel(acting.action_mean().value(), full.net.action_mean.value()), 1e-12);
  // The same window again is not a continuation either (it did not move): re-encoded, equal.
  acting.forward(ep.view());
  EXPECT_EQ(acting.encoded_steps(), T);
  EXPECT_LT(max_rel(acting.value().value(), full.net.value.value()), 1e-12);
}

// What exact resume relies on: a network that starts cold on a window (as after loading a
// checkpoint) computes bit for bit what one that followed the episodes step by step does.
TEST(ActingNetwork, ReencodedTokensEqualCachedOnesBitForBit) {
  const env::Morphology body = test::hopper_like();
  OdmModel<float> model(paper_preset(), {family_of(body, "hopper")});
  std::mt19937_64 init(7);
  model.reset(init);
  const Index N = 4;
  ActingNetwork<float> followed(model, "hopper", body, N), cold(model, "hopper", body, N);
  Episodes<float> ep(body, N, model.window());
  auto reset = [](Index i, Index t) { return i == 3 && t == 9; };
  for (int t = 0; t < 14; ++t) ep.step(reset), followed.forward(ep.view());
  ASSERT_EQ(followed.encoded_steps(), 1);
  cold.forward(ep.view());
  ASSERT_EQ(cold.encoded_steps(), model.window());
  EXPECT_TRUE(RowMatrix<float>(followed.action_mean().value()) == RowMatrix<float>(cold.action_mean().value()));
  EXPECT_TRUE(RowMatrix<float>(followed.value().value()) == RowMatrix<float>(cold.value().value()));
}

// Float at the paper preset, the padded Unimal layout (masked cells, 5 of 12 limbs present):
// equal to the full forward to float rounding; no allocation per steady step; memory.
TEST(ActingNetwork, PaperPresetUnimalInFloat) {
  const env::Morphology body = test::unimal_like("unimal-5", 5);
  OdmModel<float> model(paper_preset(), {family_of(body, "unimal")});
  std::mt19937_64 init(8);
  model.reset(init);
  const Index N = 4;
  ActingNetwork<float> acting(model, "unimal", body, N);
  FullForward<float> full(model, "unimal", body, N);
  Episodes<float> ep(body, N, model.window());
  auto reset = [](Index i, Index t) { return i == 2 && t == 6; };
  double worst = 0;
  for (int t = 0; t < 13; ++t) {
    ep.step(reset);
    acting.forward(ep.view());
    full.run(model, ep.view());
    worst = std::max({worst, max_rel(acting.action_mean().value(), full.net.action_mean.value()),
                      max_rel(acting.value().value(), full.net.value.value())});
  }
  EXPECT_LT(worst, 1e-5);
  std::printf("paper preset, unimal, float: worst relative difference to the full forward %.2e\n", worst);
  ep.step(reset);
  {
    test::AllocationWindow window;
    acting.forward(ep.view());
    EXPECT_EQ(window.count(), 0) << "largest " << window.largest();
  }
  EXPECT_EQ(acting.encoded_steps(), 1);
  const double acting_mib = double(acting.bytes_reserved()) / (1 << 20);
  const double full_mib = double(full.g.bytes_reserved()) / (1 << 20);
  std::printf("graph memory for %ld copies: acting %.1f MiB, training-graph forward %.1f MiB\n",
              long(N), acting_mib, full_mib);
  EXPECT_LT(acting_mib, full_mib / 5);
}

TEST(ActingNetwork, ErrorsNameWhatIsWrong) {
  const env::Morphology body = test::tiny_body();
  OdmModel<double> model(test::tiny_config(), {family_of(body, "tiny")});
  EXPECT_THROW(ActingNetwork<double>(model, "hopper", body, 2), ValueError);
  EXPECT_THROW(ActingNetwork<double>(model, "tiny", body, 0), ValueError);
  ActingNetwork<double> acting(model, "tiny", body, 2);
  Episodes<double> ep(body, 3, model.window());  // 3 windows for a network of 2 copies
  ep.step([](Index, Index) { return false; });
  try {
    acting.forward(ep.view());
    FAIL();
  } catch (const ShapeError& e) {
    EXPECT_NE(std::string(e.what()).find("ActingNetwork::forward: observations"), std::string::npos)
        << e.what();
  }
}

}  // namespace
}  // namespace odm::model
