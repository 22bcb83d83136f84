// Writes what the PyTorch golden test of the Decision Transformer compares
// (tests/torch/check_dt_golden.py): a small DT's weights (double; LayerNorms perturbed, so their
// gradients are tested in general position), a batch of 3 windows of 4 steps with padding at the
// front of two of them, the dropout masks odm drew (p 0.1), and the actions, loss and every
// parameter's gradient odm computes.
// Usage: dt_golden_dump <output folder>
#include <cstdio>
#include <random>
#include <string>

#include "odm/io/checkpoint.hpp"
#include "odm/model/decision_transformer.hpp"
#include "support/golden_dump.hpp"

int main(int argc, char** argv) {
  using namespace odm;
  if (argc != 2) {
    std::fprintf(stderr, "usage: %s <output folder>\n", argv[0]);
    return 2;
  }
  const std::string dir = argv[1];
  std::mt19937_64 rng(2027);
  model::DtConfig c;
  c.state_dim = 5, c.act_dim = 3, c.context = 4, c.width = 16, c.layers = 2, c.max_timestep = 12, c.dropout = 0.1;
  model::DecisionTransformer<double> m(c);
  m.reset(rng);
  std::normal_distribution<double> n(0, 0.2);
  for (auto& p : nn::parameters<double>(m))
    if (p.name.find("ln") != std::string::npos)
      for (Index i = 0; i < p.size(); ++i) p.slot->value[i] += n(rng);
  const Index B = 3, K = c.context;
  model::DtGraph<double> G(m, B, model::DtGraphMode::training);
  test::Dump d;
  G.states.value() = d.add("states", test::random_normal(B * K, c.state_dim, rng));
  G.actions.value() = d.add("actions", test::random_normal(B * K, c.act_dim, rng).array().tanh().matrix());
  G.returns_to_go.value() = d.add("returns_to_go", test::random_normal(B * K, 1, rng));
  G.target_actions->value() = d.add("target_actions", test::random_normal(B * K, c.act_dim, rng).array().tanh().matrix());
  test::DumpMask valid(B, K), timesteps(B, K);
  const Index padded[] = {0, 2, 1};
  for (Index b = 0; b < B; ++b)
    for (Index t = 0; t < K; ++t) {
      valid(b, t) = t >= padded[b];
      timesteps(b, t) = valid(b, t) ? std::uint8_t((3 * b + t - padded[b]) % c.max_timestep) : 0;
      G.valid.mutable_data()[b * K + t] = valid(b, t);
      G.timesteps.mutable_data()[b * K + t] = timesteps(b, t);
    }
  G.masks_from_valid();
  nn::Dropout<double> drop(c.dropout, 11);
  for (std::size_t i = 0; i < G.dropout_masks.size(); ++i) {
    drop.sample(G.dropout_masks[i]);
    d.add("dropout_mask." + std::to_string(i), G.dropout_masks[i].value());
  }
  G.g.forward();
  G.g.backward(*G.loss);
  d.add_mask("valid", valid);
  d.add_mask("timesteps", timesteps);
  d.add("action_pred", G.action_pred.value());
  d.add("loss", G.loss->value());
  d.add_grads(nn::parameters<double>(m));
  io::save_checkpoint<double>(dir + "/dt.safetensors", m);
  io::write_safetensors(dir + "/dt_io.safetensors", d.views,
                        {{"batch", std::to_string(B)}, {"context", std::to_string(K)}, {"width", std::to_string(c.width)},
                         {"layers", std::to_string(c.layers)}, {"max_timestep", std::to_string(c.max_timestep)},
                         {"dropout", "0.1"}, {"masks", std::to_string(G.dropout_masks.size())}});
  std::printf("wrote dt.safetensors and dt_io.safetensors to %s\n", dir.c_str());
  return 0;
}
