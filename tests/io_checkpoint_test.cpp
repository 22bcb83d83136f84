// Checkpoints of models and optimizers: exact round trips (training resumes bit for bit), the
// PyTorch layout, and refusals that name the tensor and leave the model untouched.
#include <filesystem>

#include "odm/ad/ops/mse.hpp"
#include "odm/io/checkpoint.hpp"
#include "odm/nn/mlp.hpp"
#include "odm/nn/parameters.hpp"
#include "odm/optim/adam.hpp"
#include "support/error_of.hpp"
#include "support/test_support.hpp"

namespace odm::io {
namespace {

struct CheckpointScratchDir {
  std::filesystem::path path = std::filesystem::temp_directory_path() /
                               ("odm_checkpoint_test_" + std::to_string(::getpid()));
  CheckpointScratchDir() { std::filesystem::create_directories(path); }
  ~CheckpointScratchDir() {
    std::error_code ec;
    std::filesystem::remove_all(path, ec);
  }
};
std::string checkpoint_scratch(const std::string& name) {
  static CheckpointScratchDir dir;
  return (dir.path / name).string();
}

template <class S>
std::vector<S> values_of(nn::Mlp<S>& m) {
  std::vector<S> out;
  for (auto& p : nn::parameters<S>(m)) out.insert(out.end(), p.slot->value, p.slot->value + p.size());
  return out;
}

// A small regression problem that trains an Mlp, so optimizer state is not trivial.
template <class S>
struct Trainer {
  nn::Mlp<S> model{{3, 6, 2}};
  ad::Graph<S> g;
  ad::Var<S> x, y, loss;
  optim::AdamW<S> adam;
  explicit Trainer(unsigned seed)
      : adam((init(seed), nn::parameters<S>(model)), {.lr = 0.01, .weight_decay = 0.01}) {
    x = g.input(8, 3);
    y = g.input(8, 2);
    loss = g.let(ad::mse(model(g, x), y));
    x.assign(test::random_matrix(8, 3, 11));
    y.assign(test::random_matrix(8, 2, 12));
  }
  void init(unsigned seed) {
    std::mt19937_64 rng(seed);
    model.reset(rng);
  }
  void train(int steps) {
    for (int i = 0; i < steps; ++i) {
      g.forward();
      g.backward(loss);
      adam.step();
    }
  }
};

template <class S>
void resume_is_exact() {
  Trainer<S> a(1);
  a.train(5);
  const std::string path = checkpoint_scratch(std::string("resume_") + typeid(S).name() + ".safetensors");
  save_checkpoint<S>(path, a.model, a.adam, {{"config", "{\"widths\":[3,6,2]}"}, {"obs_mean", "0.5 0.25"}});
  Trainer<S> b(2);  // different weights, fresh optimizer
  const Metadata meta = load_checkpoint<S>(path, b.model, b.adam);
  EXPECT_EQ(meta, (Metadata{{"config", "{\"widths\":[3,6,2]}"}, {"obs_mean", "0.5 0.25"}}));
  EXPECT_EQ(values_of(a.model), values_of(b.model));
  EXPECT_EQ(b.adam.steps(), 5);
  EXPECT_EQ(b.adam.state("linears.0.weight").step, 5);
  a.train(3);
  b.train(3);
  EXPECT_EQ(values_of(a.model), values_of(b.model));  // bit for bit
}

TEST(Checkpoint, FloatTrainingResumesBitForBit) { resume_is_exact<float>(); }
TEST(Checkpoint, DoubleTrainingResumesBitForBit) { resume_is_exact<double>(); }

TEST(Checkpoint, LayoutIsAPyTorchStateDict) {
  Trainer<float> a(1);
  a.train(1);
  const std::string path = checkpoint_scratch("layout.safetensors");
  save_checkpoint<float>(path, a.model, a.adam);
  const auto f = SafetensorsFile::read(path);
  EXPECT_EQ(f.find("linears.0.weight")->shape, (std::vector<std::uint64_t>{6, 3}));  // out x in
  EXPECT_EQ(f.find("linears.0.bias")->shape, (std::vector<std::uint64_t>{6}));       // 1-D
  EXPECT_EQ(f.find("norms.0.weight")->shape, (std::vector<std::uint64_t>{6}));
  EXPECT_EQ(f.find("linears.1.weight")->dtype, Dtype::F32);
  EXPECT_EQ(f.find("optim.linears.1.bias.exp_avg_sq")->shape, (std::vector<std::uint64_t>{2}));
  EXPECT_EQ(*f.find_metadata("optim.kind"), "AdamW");
  EXPECT_EQ(*f.find_metadata("optim.linears.0.weight.step"), "1");
  EXPECT_EQ(*f.find_metadata("optim.hyperparameters"),
            "lr 0.01 beta1 0.9 beta2 0.999 eps 1e-08 weight_decay 0.01");
  EXPECT_EQ(f.tensors().size(), 6u * 3);
  // a model alone loads from it, ignoring the optimizer's tensors
  Trainer<float> b(3);
  load_checkpoint<float>(path, b.model);
  EXPECT_EQ(values_of(a.model), values_of(b.model));
}

TEST(Checkpoint, MissingTensorIsNamedAndModelUntouched) {
  nn::Mlp<float> small({3, 6, 2}), big({3, 6, 6, 2});
  std::mt19937_64 rng(4);
  small.reset(rng);
  big.reset(rng);
  const std::string path = checkpoint_scratch("small.safetensors");
  save_checkpoint<float>(path, small);
  const auto before = values_of(big);
  const std::string e = test::error_of<CheckpointError>([&] { load_checkpoint<float>(path, big); });
  // big's first two layers fit (3->6, 6->6 is mis-shaped): the first problem in order is named
  EXPECT_NE(e.find("small.safetensors: tensor 'linears.1.weight' has shape [2, 6], the model expects [6, 6]"),
            std::string::npos) << e;
  EXPECT_EQ(values_of(big), before);
  nn::Mlp<float> deeper({3, 6, 2, 2});  // linears.0, 1 fit; norms.1 and linears.2 are missing
  const std::string e2 = test::error_of<CheckpointError>([&] { load_checkpoint<float>(path, deeper); });
  EXPECT_NE(e2.find("missing tensor 'norms.1.weight' (model, F32 [2])"), std::string::npos) << e2;
}

struct FirstLayer {  // the first layer of an Mlp, as a model of its own
  nn::Linear<double> l{3, 4};
  template <class F>
  void visit(F&& fn) {
    fn("linears.0", l);
  }
};
struct NamedOptim {
  nn::Linear<float> l{2, 2};
  template <class F>
  void visit(F&& fn) {
    fn("optim", l);
  }
};

TEST(Checkpoint, ExtraTensorIsNamedUnlessAllowed) {
  nn::Mlp<double> big({3, 4, 4, 2}), small({3, 4, 4});
  const std::string path = checkpoint_scratch("extra.safetensors");
  save_checkpoint<double>(path, big);
  const std::string e = test::error_of<CheckpointError>([&] { load_checkpoint<double>(path, small); });
  // small is big's first layers: everything it has fits, the rest is extra
  EXPECT_NE(e.find("unexpected tensor 'norms.1.weight' (not a parameter of this model"), std::string::npos) << e;
  auto f = SafetensorsFile::read(path);
  FirstLayer first;
  const std::string e2 = test::error_of<CheckpointError>([&] { load_checkpoint<double>(f, first); });
  EXPECT_NE(e2.find("unexpected tensor 'norms.0.weight'"), std::string::npos) << e2;
  load_checkpoint<double>(f, first, {.allow_extra = true});
  EXPECT_EQ(std::vector<double>(first.l.weight.value().data(), first.l.weight.value().data() + 12),
            std::vector<double>(nn::parameters<double>(big)[0].slot->value,
                                nn::parameters<double>(big)[0].slot->value + 12));
}

TEST(Checkpoint, DtypeMismatchIsRefusedOrConvertedOnRequest) {
  nn::Mlp<double> d({3, 4, 2});
  std::mt19937_64 rng(5);
  d.reset(rng);
  const std::string path = checkpoint_scratch("double.safetensors");
  save_checkpoint<double>(path, d);
  nn::Mlp<float> f({3, 4, 2});
  const auto before = values_of(f);
  const std::string e = test::error_of<CheckpointError>([&] { load_checkpoint<float>(path, f); });
  EXPECT_NE(e.find("tensor 'linears.0.weight' is F64, the model holds F32 (LoadOptions::convert_dtype"),
            std::string::npos) << e;
  EXPECT_EQ(values_of(f), before);
  load_checkpoint<float>(path, f, {.convert_dtype = true});
  const auto dv = values_of(d);
  const auto fv = values_of(f);
  for (std::size_t i = 0; i < dv.size(); ++i) EXPECT_EQ(fv[i], float(dv[i]));
}

TEST(Checkpoint, OptimizerStateErrorsLeaveEverythingUntouched) {
  Trainer<float> a(1);
  a.train(2);
  const std::string path = checkpoint_scratch("opt.safetensors");
  save_checkpoint<float>(path, a.model, a.adam);
  const std::string model_only = checkpoint_scratch("model_only.safetensors");
  save_checkpoint<float>(model_only, a.model);

  Trainer<float> b(2);
  const auto before = values_of(b.model);
  optim::Adam<float> plain(nn::parameters<float>(b.model), {});
  EXPECT_NE(test::error_of<CheckpointError>([&] { load_checkpoint<float>(path, b.model, plain); }).find("optimizer state is AdamW, the optimizer is Adam"),
            std::string::npos);
  EXPECT_NE(test::error_of<CheckpointError>([&] { load_checkpoint<float>(model_only, b.model, b.adam); }).find("holds no optimizer state"),
            std::string::npos);
  EXPECT_EQ(values_of(b.model), before);
  EXPECT_EQ(b.adam.steps(), 0);

  // a corrupted step counter in the metadata
  auto f = SafetensorsFile::read(path);
  std::vector<TensorView> ts;
  for (const auto& t : f.tensors()) ts.push_back({t.name, t.dtype, t.shape, f.data(t).data()});
  MetadataEntries meta = f.metadata();
  for (auto& [k, v] : meta)
    if (k == "optim.norms.0.bias.step") v = "2x";
  const std::string bad = checkpoint_scratch("bad_step.safetensors");
  write_safetensors(bad, ts, meta);
  const std::string e = test::error_of<CheckpointError>([&] { load_checkpoint<float>(bad, b.model, b.adam); });
  EXPECT_NE(e.find("metadata 'optim.norms.0.bias.step' is '2x', not a step count"), std::string::npos) << e;
  EXPECT_EQ(values_of(b.model), before);
  EXPECT_EQ(b.adam.state("linears.0.weight").step, 0);
}

TEST(Checkpoint, NumbersInMetadataRoundTripExactly) {
  const std::vector<double> stats = {0.1, -1e-300, 12345.678901234567, 0, 5e-324, 1.7976931348623157e308};
  nn::Mlp<float> m({2, 2});
  const std::string path = checkpoint_scratch("numbers.safetensors");
  save_checkpoint<float>(path, m, {{"obs_norm.mean", encode_numbers(stats)}, {"steps", "1000000"}});
  const Metadata meta = load_checkpoint<float>(path, m);
  EXPECT_EQ(decode_numbers(meta, "obs_norm.mean"), stats);
  EXPECT_EQ(decode_numbers(meta, "steps"), std::vector<double>{1e6});
  EXPECT_TRUE(decode_numbers({{"e", ""}}, "e").empty());
  EXPECT_NE(test::error_of<CheckpointError>([&] { decode_numbers(meta, "obs_norm.var"); }).find("no key 'obs_norm.var'"), std::string::npos);
  EXPECT_NE(test::error_of<CheckpointError>([&] { decode_numbers({{"k", "1 2x"}}, "k"); }).find("'k': not a list of numbers at character 2"),
            std::string::npos);
}

TEST(Checkpoint, ReservedNamesAreRefusedOnSave) {
  nn::Mlp<float> m({2, 2});
  EXPECT_THROW(save_checkpoint<float>(checkpoint_scratch("r.safetensors"), m, {{"optim.kind", "x"}}), ValueError);
  NamedOptim bad;
  EXPECT_THROW(save_checkpoint<float>(checkpoint_scratch("r.safetensors"), bad), ValueError);
  EXPECT_FALSE(std::filesystem::exists(checkpoint_scratch("r.safetensors")));
}

}  // namespace
}  // namespace odm::io
