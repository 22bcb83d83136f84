// Writes what MetaMorph's PyTorch golden test compares (tests/torch/check_metamorph_golden.py):
// the policy in float64 on two padded layouts (2- and 3-link reachers with their exteroception,
// and the same without it), its checkpoint with the shapes, a batch of padded observations with
// garbage in every padded token, the upstream gradient, the outputs [mean, value] and the
// gradient of every parameter. Usage: metamorph_golden_dump <output folder>
#include <cstdio>
#include <random>
#include <string>

#include "odm/ad/ops/shape.hpp"
#include "odm/env/multi_body_env.hpp"
#include "odm/env/planar_reacher.hpp"
#include "odm/env/time_limit.hpp"
#include "odm/io/checkpoint.hpp"
#include "odm/rl/metamorph_actor_critic.hpp"
#include "odm/rl/observation_window.hpp"
#include "support/golden_dump.hpp"

namespace {

using namespace odm;
using Reacher = env::TimeLimit<env::PlanarReacher>;

env::Morphology layout_of(bool exteroception) {
  auto spec = [](Index links) {
    env::PlanarReacherConfig c;
    c.links = links;
    return env::MultiBodyEnv<Reacher>::BodySpec{"reacher" + std::to_string(links),
                                                 [c](Index) { return Reacher(env::PlanarReacher{c}, 50); }};
  };
  env::MultiBodyEnv<Reacher> v({spec(2), spec(3)}, 1, 1, 4, exteroception);  // K 4: one token never used
  return v.morphology();
}

void dump(const std::string& dir, const std::string& tag, bool exteroception, std::mt19937_64& rng) {
  rl::MetamorphConfig c;
  c.width = 8, c.layers = 2, c.ffn = 12, c.extero_width = 5;
  rl::MetamorphActorCritic<double> policy(layout_of(exteroception), c);
  policy.reset(rng);
  std::normal_distribution<double> noise(0, 0.1);
  for (auto& p : policy.parameters())  // off the zero biases and small decoders
    for (Index i = 0; i < p.size(); ++i) p.slot->value[i] += noise(rng);
  const env::PaddedLayout l = policy.layout();
  io::save_checkpoint<double>(dir + "/" + tag + ".safetensors", policy,
                              {{"tokens", std::to_string(l.tokens)}, {"features", std::to_string(l.features)},
                               {"slots", std::to_string(l.slots)}, {"extero", std::to_string(l.extero)},
                               {"width", std::to_string(c.width)}, {"layers", std::to_string(c.layers)},
                               {"ffn", std::to_string(c.ffn)}, {"extero_width", std::to_string(c.extero_width)},
                               {"action_std", std::to_string(c.action_std)}});
  const Index B = 5;
  test::Dump d;
  test::DumpMatrix flat = test::random_normal(B, l.flat_obs_size(), rng);
  for (Index b = 0; b < B; ++b) {
    const Index links = b % 2 == 0 ? 2 : 3;
    for (Index k = 0; k < l.tokens; ++k) {
      if (k >= links) flat.block(b, k * l.features, 1, l.features).setConstant(1e6);  // must not count
      flat(b, l.token_flags_begin() + k) = k < links;
      flat(b, l.action_flags_begin() + k) = k < links;
    }
  }
  d.add("flat", flat);
  ad::Graph<double> g;
  auto net = policy.build(g, B);
  policy.set_observations(net, rl::ObservationWindow<double>::single_step(policy.morphology(), flat).view());
  auto y = g.let(ad::concat_cols(net.heads.mean, net.heads.value));
  d.add("seed", test::random_normal(y.rows(), y.cols(), rng));
  g.forward();
  g.backward(y, d.mats.back());
  d.add("y", y.value());
  d.add_grads(policy.parameters());
  io::write_safetensors(dir + "/" + tag + "_io.safetensors", d.views, {{"batch", std::to_string(B)}});
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: %s <output folder>\n", argv[0]);
    return 2;
  }
  std::mt19937_64 rng(2031);
  dump(argv[1], "with_extero", true, rng);
  dump(argv[1], "proprioception", false, rng);
  std::printf("wrote %s\n", argv[1]);
  return 0;
}
