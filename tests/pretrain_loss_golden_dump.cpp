// Writes what tests/torch/check_pretrain_loss.py compares: an ODM model (float64) holding hopper and
// the tiny body (masked cells, a padded joint), and per body and layout: the batch (inputs, targets
// with garbage where nothing may count), validity with padded steps, the weights eta_i and eta_p,
// odm's loss terms and the gradient of the total loss for every parameter the graph uses.
// Usage: pretrain_loss_golden_dump <output folder>
#include <cstdio>
#include <random>
#include <string>

#include "odm/io/checkpoint.hpp"
#include "odm/pretrain/pretrain_loss.hpp"
#include "support/golden_dump.hpp"
#include "support/model_bodies.hpp"
#include "support/model_golden.hpp"

namespace {
using namespace odm;
using Mat = test::DumpMatrix;
using test::Dump;
constexpr auto random = test::random_normal;

void dump_body(const std::string& dir, const std::string& tag, model::OdmModel<double>& model, model::Layout layout,
               const env::Morphology& body, Index B, Index T, std::mt19937_64& rng) {
  const Index K = body.joints, n = body.obs_per_joint, m = body.act_per_joint, x = body.extero;
  Dump d;
  const Mat& obs = d.add("observations", random(B * T * K, n, rng));
  const Mat& ext = d.add("exteroception", random(B * T, x, rng));
  const Mat& prev = d.add("previous_actions", random(B * T * K, m, rng));
  RowMatrix<bool> valid(B, T);
  RowMatrix<Index> ts(B, T);
  for (Index b = 0; b < B; ++b) {
    const Index first = b % T;  // sample 0 full, then 1, 2, ... padded steps
    for (Index h = 0; h < T; ++h) valid(b, h) = h >= first, ts(b, h) = valid(b, h) ? h - first + b : 0;
  }
  // Targets: garbage (1e7) at padded steps and in masked cells, where nothing may count.
  Mat ta0 = random(B * T, K * m, rng), to0 = random(B * T, K * n, rng), tx0 = random(B * T, x, rng);
  for (Index r = 0; r < B * T; ++r) {
    const bool v = valid(r / T, r % T);
    for (Index k = 0; k < K; ++k) {
      for (Index c = 0; c < m; ++c)
        if (!v || !body.act_mask(k, c)) ta0(r, k * m + c) = 1e7;
      for (Index c = 0; c < n; ++c)
        if (!v || !body.obs_mask(k, c)) to0(r, k * n + c) = 1e7;
    }
    if (!v) tx0.row(r).setConstant(1e7);
  }
  const Mat& ta = d.add("target_actions", ta0);
  const Mat& to = d.add("target_observations", to0);
  const Mat& tx = d.add("target_exteroception", tx0);
  const double eta_i = 0.7, eta_p = 0.3;
  ad::Graph<double> g;
  auto net = model.build(g, body.name, body, B, T);
  pretrain::PretrainLoss<double> loss(g, net, layout, {eta_i, eta_p});
  model.set_inputs(net, {obs, ext, prev, valid, ts});
  loss.set_targets(net, {ta, to, tx, valid});
  g.forward();
  g.backward(loss.total);
  d.add_mask("obs_mask", body.obs_mask);
  d.add_mask("act_mask", body.act_mask);
  d.add_mask("valid", valid);
  d.add("timesteps", ts.cast<double>());
  Mat terms(1, 5);
  terms << loss.total.value()(0, 0), loss.imitation.value()(0, 0), loss.prediction.value()(0, 0), eta_i, eta_p;
  d.add("loss_terms", terms);
  for (auto& p : model.parameters_for(body.name))
    if (p.touched()) d.add("grad." + p.name, Eigen::Map<Mat>(p.slot->grad, p.slot->rows, p.slot->cols));
  io::write_safetensors(dir + "/" + tag + "_" + body.name + "_io.safetensors", d.views, {{"body", body.name}});
}

void dump_model(const std::string& dir, const std::string& tag, model::ModelConfig c, std::mt19937_64& rng) {
  const env::Morphology hopper = test::hopper_like(), tiny = test::tiny_body("tiny");
  model::OdmModel<double> model(c, {model::family_of(hopper, "hopper"), model::family_of(tiny, "tiny")});
  model.reset(rng);
  test::save_golden_model(dir + "/" + tag + ".safetensors", model, c, rng);
  dump_body(dir, tag, model, c.layout, hopper, 3, c.window, rng);
  dump_body(dir, tag, model, c.layout, tiny, 3, c.window, rng);
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: %s <output folder>\n", argv[0]);
    return 2;
  }
  std::mt19937_64 rng(2029);
  model::ModelConfig c;
  c.preset = "golden";
  c.width = 8, c.encoder_layers = 2, c.encoder_ffn = 12, c.time_layers = 2, c.time_ffn = 16;
  c.window = 3, c.timestep_buckets = 8;
  dump_model(argv[1], "interleaved", c, rng);
  c.layout = model::Layout::step_tokens;
  c.prompt = false, c.refine_action = false, c.refine_state = false;
  dump_model(argv[1], "step_tokens", c, rng);
  std::printf("wrote %s\n", argv[1]);
  return 0;
}
