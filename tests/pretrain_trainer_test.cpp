// The pretrainer (include/odm/pretrain/pretrainer.hpp) and its curriculum: a tiny curriculum of two
// bodies and two pioneers each learns in seconds; the paper's order and expert-first rotation;
// budgets in samples and epochs; freezing across stages (the other body's tensors and AdamW
// state bit-equal, the backbone moving); a resumed run equals the uninterrupted one bit for bit
// (curriculum and mixed); a steady step allocates nothing; bad input is refused by name.
#include "support/allocation_counter.hpp"

#include <cstdio>
#include <filesystem>

#include "odm/data/episode_split.hpp"
#include "odm/io/checkpoint.hpp"
#include "odm/pretrain/pretrainer.hpp"
#include "support/error_of.hpp"
#include "support/model_bodies.hpp"
#include "support/pretrain_fixtures.hpp"
#include "support/test_support.hpp"

namespace odm::pretrain {
namespace {
using S = float;

struct World {
  env::Morphology hopper = test::hopper_like(), tiny = test::tiny_body("tiny");
  std::vector<PretrainSource> sources;
  World() {
    auto add = [&](const env::Morphology& body, const char* family, const char* level, double noise,
                   std::uint64_t seed) {
      auto [train, held] = data::split_episodes(
          test::synthetic_dataset(body, 24, 30, noise, seed, std::string(family) + " " + level), 0.2);
      sources.push_back({family, level, std::string(family) + "-" + level, std::move(train), std::move(held)});
    };
    // Listed against the paper's order and expert-last, so the curriculum must reorder them.
    add(tiny, "tiny", "random", 1.0, 1);
    add(tiny, "tiny", "expert", 0.0, 2);
    add(hopper, "hopper", "random", 1.0, 3);
    add(hopper, "hopper", "expert", 0.0, 4);
  }
  std::vector<model::BodyFamily> families() const {
    return {model::family_of(tiny, "tiny"), model::family_of(hopper, "hopper")};
  }
  CurriculumSpec spec(double samples_per_stage, Index batch = 8, bool mixed = false) const {
    CurriculumSpec c;
    c.batch = batch;
    c.rotate_every = 3;
    c.mixed = mixed;
    for (const char* family : {"tiny", "hopper"}) {
      StageSpec s{family, {}, {BudgetUnit::samples, samples_per_stage}};
      for (std::size_t d = 0; d < sources.size(); ++d)
        if (sources[d].family == family) s.pioneers.push_back({Index(d), sources[d].level, sources[d].train.steps()});
      c.stages.push_back(s);
    }
    return c;
  }
};

PretrainerConfig fast_config() {
  PretrainerConfig c;
  c.optim.lr = 3e-3;
  c.optim.warmup = 5;
  c.optim.min_lr = 3e-4;
  c.seed = 7;
  c.validation_batches = 2;
  return c;
}

TEST(Curriculum, PaperOrderExpertFirstRotationAndBudgets) {
  World w;
  const Curriculum plan(w.spec(8 * 10 + 1));  // 81 samples at batch 8: 11 batches a stage
  ASSERT_EQ(plan.stages().size(), 2u);
  EXPECT_EQ(plan.stages()[0].family, "hopper");  // the paper's order, whatever the listing
  EXPECT_EQ(plan.stages()[1].family, "tiny");
  EXPECT_EQ(plan.stages()[0].batches, 11);
  EXPECT_EQ(plan.stages()[1].first_batch, 11);
  EXPECT_EQ(plan.total_batches(), 22);
  std::mt19937_64 rng(1);
  // Rotation every 3 batches, expert (dataset 3) first, then random (dataset 2).
  const std::vector<Index> want = {3, 3, 3, 2, 2, 2, 3, 3, 3, 2, 2};
  for (long b = 0; b < 11; ++b) EXPECT_EQ(plan.dataset_for(b, rng), want[std::size_t(b)]) << "batch " << b;
  EXPECT_EQ(plan.dataset_for(11, rng), 1);  // tiny's expert
  EXPECT_TRUE(plan.ends_stage(10));
  EXPECT_FALSE(plan.ends_stage(11));

  CurriculumSpec as_given = w.spec(80);
  as_given.paper_order = false, as_given.expert_first = false;
  const Curriculum given(as_given);
  EXPECT_EQ(given.stages()[0].family, "tiny");
  EXPECT_EQ(given.dataset_for(0, rng), 0);  // tiny's random, as listed

  CurriculumSpec epochs = w.spec(1);
  epochs.stages[0].budget = {BudgetUnit::epochs, 2.0};
  const double steps = double(w.sources[0].train.steps() + w.sources[1].train.steps());
  const Curriculum by_epochs(epochs);
  EXPECT_EQ(by_epochs.stages()[1].batches, long(std::ceil(2 * steps / 8)));  // tiny is stage 1

  const Curriculum mixed(w.spec(80, 8, true));
  ASSERT_EQ(mixed.stages().size(), 1u);
  EXPECT_EQ(mixed.total_batches(), 20);
  std::vector<int> seen(4, 0);
  for (int i = 0; i < 400; ++i) ++seen[std::size_t(mixed.dataset_for(0, rng))];
  for (int d = 0; d < 4; ++d) EXPECT_GT(seen[std::size_t(d)], 50) << "dataset " << d;  // each drawn
}

TEST(Curriculum, Refusals) {
  World w;
  CurriculumSpec c = w.spec(80);
  c.stages[0].budget.amount = 0;
  EXPECT_NE(test::error_of([&] { Curriculum x(c); }).find("stage 'tiny' budget 0"), std::string::npos);
  c = w.spec(80);
  c.stages[1].pioneers.clear();
  EXPECT_NE(test::error_of([&] { Curriculum x(c); }).find("stage 'hopper' has no datasets"), std::string::npos);
  c = w.spec(80);
  c.stages[1].family = "tiny";
  EXPECT_NE(test::error_of([&] { Curriculum x(c); }).find("'tiny' has two stages"), std::string::npos);
}

TEST(Pretrainer, TinyCurriculumLearnsBothBodies) {
  World w;
  model::OdmModel<S> model(test::pretrain_test_config(), w.families());
  std::mt19937_64 init(1);
  model.reset(init);
  Pretrainer<S> trainer(model, w.sources, Curriculum(w.spec(8 * 150)), fast_config());
  const auto before = trainer.validate();
  while (!trainer.finished()) trainer.step();
  const auto after = trainer.validate();
  for (Index d : {1, 3}) {  // the experts: a deterministic policy, learnable
    std::printf("%s: action MSE %.4f -> %.4f, state MSE %.4f -> %.4f\n", w.sources[std::size_t(d)].label.c_str(),
                before[std::size_t(d)].action_mse, after[std::size_t(d)].action_mse,
                before[std::size_t(d)].state_mse, after[std::size_t(d)].state_mse);
    EXPECT_LT(after[std::size_t(d)].action_mse, 0.5 * before[std::size_t(d)].action_mse) << w.sources[std::size_t(d)].label;
    EXPECT_LT(after[std::size_t(d)].state_mse, 0.8 * before[std::size_t(d)].state_mse) << w.sources[std::size_t(d)].label;
  }
}

// The model's timestep origin decides which timestep-embedding rows a batch reads (docs/design/
// 0071): with `window` only rows 0 .. T_w - 1, whatever the episode's age (so rows past them keep
// their first-moment state at zero); with `episode` the episodes' 30 steps reach rows past T_w.
TEST(Pretrainer, TimestepOriginDecidesTheEmbeddingRowsTrained) {
  for (const auto origin : {model::TimestepOrigin::window, model::TimestepOrigin::episode}) {
    World w;
    model::ModelConfig c = test::pretrain_test_config();
    c.timestep_origin = origin;
    model::OdmModel<S> model(c, w.families());
    std::mt19937_64 init(3);
    model.reset(init);
    Pretrainer<S> trainer(model, w.sources, Curriculum(w.spec(8 * 6)), fast_config());
    for (int i = 0; i < 6; ++i) trainer.step();
    const auto& m = trainer.optimizer().state("timestep.weight").exp_avg;  // buckets x e
    ASSERT_EQ(m.size(), c.timestep_buckets * c.width);
    const auto rows_past_window = m.tail((c.timestep_buckets - c.window) * c.width);
    const auto first_rows = m.head(c.window * c.width);
    EXPECT_GT(first_rows.abs().maxCoeff(), 0.0f);
    if (origin == model::TimestepOrigin::window)
      EXPECT_EQ(rows_past_window.abs().maxCoeff(), 0.0f) << "rows past T_w were trained";
    else
      EXPECT_GT(rows_past_window.abs().maxCoeff(), 0.0f) << "episode steps past T_w never reached their rows";
  }
}

struct Snapshot {
  std::vector<std::vector<S>> values;
  std::vector<optim::AdamParamState<S>> states;
  bool operator==(const Snapshot& o) const {
    if (values != o.values || states.size() != o.states.size()) return false;
    for (std::size_t i = 0; i < states.size(); ++i)
      if (states[i].step != o.states[i].step || !(states[i].exp_avg == o.states[i].exp_avg).all() ||
          !(states[i].exp_avg_sq == o.states[i].exp_avg_sq).all())
        return false;
    return true;
  }
};
Snapshot snapshot(optim::AdamW<S>& adam, const std::string& prefix) {
  Snapshot s;
  for (std::size_t i = 0; i < adam.params().size(); ++i) {
    const auto& p = adam.params()[i];
    if (!prefix.empty() && !nn::under_prefix(prefix, p.name)) continue;
    s.values.emplace_back(p.slot->value, p.slot->value + p.size());
    s.states.push_back(adam.state(i));
  }
  return s;
}

TEST(Pretrainer, OtherBodiesStayBitEqualAcrossStages) {
  World w;
  model::OdmModel<S> model(test::pretrain_test_config(), w.families());
  std::mt19937_64 init(2);
  model.reset(init);
  Pretrainer<S> trainer(model, w.sources, Curriculum(w.spec(8 * 12)), fast_config());
  const Snapshot tiny_start = snapshot(trainer.optimizer(), "bodies.tiny");
  const Snapshot backbone_start = snapshot(trainer.optimizer(), "time_model");
  while (trainer.current_stage() == 0 && !trainer.finished()) trainer.step();  // hopper's stage
  EXPECT_TRUE(snapshot(trainer.optimizer(), "bodies.tiny") == tiny_start);
  EXPECT_EQ(trainer.optimizer().state("bodies.tiny.proj_a.linears.0.weight").step, 0);
  const Snapshot hopper_end = snapshot(trainer.optimizer(), "bodies.hopper");
  const Snapshot backbone_mid = snapshot(trainer.optimizer(), "time_model");
  EXPECT_FALSE(backbone_mid == backbone_start);
  trainer.validate();  // forward only: changes nothing
  EXPECT_TRUE(snapshot(trainer.optimizer(), "bodies.hopper") == hopper_end);
  while (!trainer.finished()) trainer.step();  // tiny's stage
  EXPECT_TRUE(snapshot(trainer.optimizer(), "bodies.hopper") == hopper_end);
  EXPECT_FALSE(snapshot(trainer.optimizer(), "bodies.tiny") == tiny_start);
  EXPECT_FALSE(snapshot(trainer.optimizer(), "time_model") == backbone_mid);
  EXPECT_EQ(trainer.optimizer().state("bodies.tiny.proj_a.linears.0.weight").step, 12);
}

void resume_equals_uninterrupted(bool mixed, Index shards = 1) {
  const std::string path = ::testing::TempDir() + "pretrain_resume_" + (mixed ? "mixed" : "stages") +
                           std::to_string(shards) + ".safetensors";
  auto make = [&](World& w, model::OdmModel<S>& m) {
    std::mt19937_64 init(3);
    m.reset(init);
    PretrainerConfig config = fast_config();
    config.shards = shards;
    return std::make_unique<Pretrainer<S>>(m, w.sources, Curriculum(w.spec(8 * 10, 8, mixed)), config);
  };
  World wa, wb, wc;
  model::OdmModel<S> ma(test::pretrain_test_config(), wa.families()), mb(test::pretrain_test_config(), wb.families()),
      mc(test::pretrain_test_config(), wc.families());
  auto a = make(wa, ma);
  while (!a->finished()) a->step();

  auto b = make(wb, mb);
  for (int i = 0; i < 13; ++i) b->step();  // into the second stage: across a stage boundary
  b->validate();
  io::StateWriter state;
  b->save_state(state);
  io::save_checkpoint<S>(path, mb, b->optimizer(), {{"odm.run_state", state.text()}});
  b.reset();

  auto c = make(wc, mc);  // a fresh process's view: new model, new trainer, then the checkpoint
  const io::Metadata meta = io::load_checkpoint<S>(path, mc, c->optimizer());
  auto r = io::StateReader::from_text(meta.at("odm.run_state"), "test");
  c->load_state(r);
  r.finish();
  EXPECT_EQ(c->batches_done(), 13);
  while (!c->finished()) c->step();
  EXPECT_TRUE(snapshot(a->optimizer(), "") == snapshot(c->optimizer(), ""));
  std::filesystem::remove(path);
}
TEST(Pretrainer, ResumeEqualsUninterruptedRun) { resume_equals_uninterrupted(false); }
TEST(Pretrainer, ResumeEqualsUninterruptedMixedRun) { resume_equals_uninterrupted(true); }
// Micro-batches (the shards a data-parallel job shares out): each shard's sampler resumes too.
TEST(Pretrainer, ResumeEqualsUninterruptedShardedRun) { resume_equals_uninterrupted(false, 2); }

// Two shards of B/2 windows: a different stream from one batch of B (shard 1 has its own), the
// same loss scale (a mean over shards), and training still learns.
TEST(Pretrainer, ShardsAverageTheirGradients) {
  World wa, wb;
  model::OdmModel<S> ma(test::pretrain_test_config(), wa.families()), mb(test::pretrain_test_config(), wb.families());
  std::mt19937_64 ia(3), ib(3);
  ma.reset(ia), mb.reset(ib);
  PretrainerConfig sharded = fast_config();
  sharded.shards = 4;
  Pretrainer<S> one(ma, wa.sources, Curriculum(wa.spec(8 * 80)), fast_config());
  Pretrainer<S> four(mb, wb.sources, Curriculum(wb.spec(8 * 80)), sharded);
  const StepResult r1 = one.step(), r4 = four.step();
  EXPECT_EQ(r1.dataset, r4.dataset);  // the mixing and curriculum draws do not depend on shards
  EXPECT_NEAR(r4.loss, r1.loss, 0.5 * r1.loss);  // the mean over shards, not their sum
  EXPECT_NE(r4.loss, r1.loss);  // other windows: shards 1..3 draw from their own streams
  // Learning through the accumulator: the experts' held-out action MSE falls as with one batch.
  const auto before = four.validate();
  while (!four.finished()) four.step();
  const auto after = four.validate();
  for (Index d : {1, 3})
    EXPECT_LT(after[std::size_t(d)].action_mse, 0.7 * before[std::size_t(d)].action_mse) << wb.sources[std::size_t(d)].label;
}

TEST(Pretrainer, SteadyStepAllocatesNothing) {
  for (Index shards : {1, 2}) {  // one batch, and micro-batches through the gradient accumulator
    World w;
    model::OdmModel<S> model(test::pretrain_test_config(), w.families());
    std::mt19937_64 init(4);
    model.reset(init);
    PretrainerConfig config = fast_config();
    config.shards = shards;
    Pretrainer<S> trainer(model, w.sources, Curriculum(w.spec(8 * 20)), config);
    for (int i = 0; i < 7; ++i) trainer.step();  // both hopper graphs' pioneers seen
    test::AllocationWindow window;
    trainer.step();
    EXPECT_EQ(window.count(), 0) << "shards " << shards << ": largest " << window.largest();
  }
}

TEST(Pretrainer, BadInputIsRefusedByName) {
  World w;
  // A dataset of a body the model lacks.
  {
    model::OdmModel<S> model(test::pretrain_test_config(), {model::family_of(w.hopper, "hopper")});
    const std::string e = test::error_of([&] { Pretrainer<S> t(model, w.sources, Curriculum(w.spec(80)), fast_config()); });
    EXPECT_NE(e.find("no modules for body family 'tiny'"), std::string::npos) << e;
  }
  // Shards that do not divide the batch.
  {
    model::OdmModel<S> model(test::pretrain_test_config(), w.families());
    PretrainerConfig c = fast_config();
    c.shards = 3;
    const std::string e = test::error_of([&] { Pretrainer<S> t(model, w.sources, Curriculum(w.spec(80)), c); });
    EXPECT_NE(e.find("shards 3 must divide the batch (8 windows) and be a multiple of the ranks (1)"),
              std::string::npos) << e;
  }
  // A dataset whose widths are not its family's.
  {
    World v;
    v.sources[0].family = "hopper";
    model::OdmModel<S> model(test::pretrain_test_config(), w.families());
    CurriculumSpec spec = w.spec(80);
    const std::string e = test::error_of([&] { Pretrainer<S> t(model, v.sources, Curriculum(spec), fast_config()); });
    EXPECT_NE(e.find("dataset 0 ('tiny-random', body 'tiny') has K, n, m, x = 3, 3, 2, 2; the model's family "
                     "'hopper' is 3, 2, 1, 5"), std::string::npos) << e;
  }
  // NaN in the data: refused when the dataset is finished (read, split), by column and row.
  {
    data::Dataset d = test::synthetic_dataset(w.hopper, 4, 10, 0.0, 9, "nan");
    d.observations(17, 2) = std::numeric_limits<float>::quiet_NaN();
    const std::string e = test::error_of([&] { data::split_episodes(d, 0.25); });
    EXPECT_NE(e.find("'observations' row 17 column 2 is nan"), std::string::npos) << e;
  }
  // A NaN that reaches the model (a parameter here): the step stops before the optimizer moves.
  {
    model::OdmModel<S> model(test::pretrain_test_config(), w.families());
    std::mt19937_64 init(5);
    model.reset(init);
    Pretrainer<S> t(model, w.sources, Curriculum(w.spec(80)), fast_config());
    t.step();
    auto& p = t.optimizer().params()[t.optimizer().index_of("bodies.hopper.embed_o.linears.0.weight")];
    p.slot->value[0] = std::numeric_limits<float>::quiet_NaN();
    const Snapshot before = snapshot(t.optimizer(), "time_model");
    const std::string e = test::error_of<NonFiniteError>([&] { t.step(); });
    EXPECT_NE(e.find("batch 1 (stage 'hopper', dataset 'hopper-expert'): the loss is nan"), std::string::npos) << e;
    EXPECT_NE(e.find("parameter 'bodies.hopper.embed_o.linears.0.weight' holds nan at entry 0"), std::string::npos) << e;
    EXPECT_TRUE(snapshot(t.optimizer(), "time_model") == before);
    EXPECT_EQ(t.batches_done(), 1);
  }
  // Too few episodes to hold any out.
  {
    const data::Dataset one = test::synthetic_dataset(w.hopper, 1, 10, 0.0, 9, "one");
    EXPECT_NE(test::error_of([&] { data::split_episodes(one, 0.1); }).find("1 episode (10 steps)"), std::string::npos);
  }
}

}  // namespace
}  // namespace odm::pretrain
