// Writes what the ODM model's PyTorch golden test compares (tests/torch/check_model_golden.py):
// one model holding hopper, humanoid (masked cells) and a padded Unimal body, in float64, its
// checkpoint, and per body: the raw batch (garbage in every cell that must not count), the
// body's masks, validity and timesteps, the upstream gradient, the outputs [mean, value, state]
// and the gradient of every parameter the body's graph uses. Two models: the interleaved layout
// with prompt and both refinements, and the public code's step tokens without them.
// Usage: model_golden_dump <output folder>
#include <cstdio>
#include <limits>
#include <random>
#include <string>

#include "odm/ad/ops/shape.hpp"
#include "odm/io/checkpoint.hpp"
#include "odm/model/odm_model.hpp"
#include "support/golden_dump.hpp"
#include "support/model_golden.hpp"
#include "support/model_bodies.hpp"

namespace {

using namespace odm;
using test::Dump;
constexpr auto random = test::random_normal;

void dump_body(const std::string& dir, const std::string& tag, model::OdmModel<double>& model,
               const env::Morphology& body, Index B, Index T, std::mt19937_64& rng) {
  const Index K = body.joints, n = body.obs_per_joint, m = body.act_per_joint;
  Dump d;
  d.add("observations", random(B * T * K, n, rng));
  d.add("exteroception", random(B * T, body.extero, rng));
  d.add("previous_actions", random(B * T * K, m, rng));
  RowMatrix<bool> valid = RowMatrix<bool>::Constant(B, T, true);
  RowMatrix<Index> ts(B, T);
  for (Index b = 0; b < B; ++b) {
    const Index first = b % 2 == 0 ? b % T : 0;  // sample 0 full, sample 2 padded, ...
    for (Index h = 0; h < T; ++h) {
      valid(b, h) = h >= first;
      ts(b, h) = valid(b, h) ? h - first + 2 * b : 12345;
    }
  }
  // Garbage where nothing may count: a big value in masked cells, padded steps, a_{-1}.
  for (Index r = 0; r < B * T; ++r) {
    const Index b = r / T, h = r % T;
    const bool v = valid(b, h), pv = h > 0 && valid(b, h - 1);
    for (Index k = 0; k < K; ++k) {
      for (Index c = 0; c < n; ++c)
        if (!v || !body.obs_mask(k, c)) d.mats[0](r * K + k, c) = 1e7;
      for (Index c = 0; c < m; ++c)
        if (!pv || !body.act_mask(k, c)) d.mats[2](r * K + k, c) = -1e7;
    }
    if (!v) d.mats[1].row(r).setConstant(1e7);
  }
  ad::Graph<double> g;
  auto net = model.build(g, body.name, body, B, T);
  model.set_inputs(net, {d.mats[0], d.mats[1], d.mats[2], valid, ts});
  auto y = g.let(ad::concat_cols(net.action_mean, net.value, net.state_prediction));
  d.add("seed", random(y.rows(), y.cols(), rng));
  g.forward();
  g.backward(y, d.mats.back());
  d.add("y", y.value());
  d.add_mask("obs_mask", body.obs_mask);
  d.add_mask("act_mask", body.act_mask);
  d.add_mask("valid", valid);
  test::DumpMatrix tsd = ts.cast<double>();
  d.add("timesteps", tsd);
  d.add_grads(model.parameters_for(body.name));
  io::write_safetensors(dir + "/" + tag + "_" + body.name + "_io.safetensors", d.views,
                        {{"body", body.name}, {"batch", std::to_string(B)}, {"window", std::to_string(T)}});
}

void dump_model(const std::string& dir, const std::string& tag, model::ModelConfig c,
                std::mt19937_64& rng) {
  const env::Morphology hopper = test::hopper_like(), humanoid = test::humanoid_like(),
                        unimal = test::unimal_like("unimal", 5);
  model::OdmModel<double> model(c, {model::family_of(hopper, "hopper"),
                                    model::family_of(humanoid, "humanoid"),
                                    model::family_of(unimal, "unimal")});
  model.reset(rng);
  test::save_golden_model(dir + "/" + tag + ".safetensors", model, c, rng);
  dump_body(dir, tag, model, hopper, 3, c.window, rng);
  dump_body(dir, tag, model, humanoid, 3, c.window, rng);
  dump_body(dir, tag, model, unimal, 3, c.window, rng);
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: %s <output folder>\n", argv[0]);
    return 2;
  }
  const std::string dir = argv[1];
  std::mt19937_64 rng(2027);
  model::ModelConfig c;
  c.preset = "golden";
  c.width = 8, c.encoder_layers = 2, c.encoder_ffn = 12, c.time_layers = 2, c.time_ffn = 16;
  c.window = 3, c.timestep_buckets = 4;  // sample 1 reaches step 4: the last bucket
  c.token_hidden = {10};
  dump_model(dir, "interleaved", c, rng);
  c.layout = model::Layout::step_tokens;
  c.prompt = false, c.refine_action = false, c.refine_state = false;
  dump_model(dir, "step_tokens", c, rng);
  std::printf("wrote %s\n", dir.c_str());
  return 0;
}
