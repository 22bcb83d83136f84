// Writes what the PyTorch golden test compares (tests/torch/check_transformer_golden.py):
// odm's weights as checkpoints, and the inputs, masks, upstream gradient, outputs and every
// gradient odm computes, in float64, for
//   attention: MultiHeadAttention, 2 heads, cross attention from 3 queries to 5 keys per sequence
//              with a key-padding mask, batch 3 (one sequence with 2 valid keys)
//   block:     TransformerBlock, 2 heads, ffn 24, causal self-attention with a key-padding mask
//   stack:     TransformerStack, 2 blocks + ln_f, causal, no mask
// Usage: transformer_golden_dump <output folder>
#include <cstdio>
#include <random>
#include <string>

#include "odm/io/checkpoint.hpp"
#include "odm/nn/transformer.hpp"
#include "support/golden_dump.hpp"

namespace {

using namespace odm;
using BoolRows = test::DumpMask;
using test::Dump;
constexpr auto random = test::random_normal;

// Non-trivial LayerNorm gains and biases, so their gradients are tested in general position.
template <class Module>
void perturb_norms(Module& m, std::mt19937_64& rng) {
  std::normal_distribution<double> n(0, 0.2);
  for (auto& p : nn::parameters<double>(m))
    if (p.name.find("ln") != std::string::npos)
      for (Index i = 0; i < p.size(); ++i) p.slot->value[i] += n(rng);
}

BoolRows padding(Index batch, Index len, std::vector<Index> valid) {
  BoolRows m(batch, len);
  for (Index b = 0; b < batch; ++b)
    for (Index j = 0; j < len; ++j) m(b, j) = j < valid[std::size_t(b)];
  return m;
}

void dump_attention(const std::string& dir, std::mt19937_64& rng) {
  const Index batch = 3, tq = 3, tk = 5, width = 8;
  nn::MultiHeadAttention<double, 2> mha(width);
  mha.reset(rng);
  const BoolRows keep = padding(batch, tk, {5, 2, 4});
  ad::Graph<double> g;
  auto x = g.input(batch * tq, width, ad::GradMode::accumulate);
  auto mem = g.input(batch * tk, width, ad::GradMode::accumulate);
  nn::AttentionContext ctx{batch, false, g.mask(batch, tk)};
  ctx.key_mask->assign(keep.cast<bool>());
  auto y = g.let(mha(x, mem, ctx));
  Dump d;
  d.add("x", random(batch * tq, width, rng));
  d.add("memory", random(batch * tk, width, rng));
  d.add("seed", random(batch * tq, width, rng));
  x.assign(d.mats[0]), mem.assign(d.mats[1]);
  x.grad().setZero(), mem.grad().setZero();
  g.forward();
  g.backward(y, d.mats[2]);
  d.add_mask("key_mask", keep);
  d.add("y", y.value());
  d.add("grad.x", x.grad());
  d.add("grad.memory", mem.grad());
  d.add_grads(nn::parameters<double>(mha));
  io::save_checkpoint<double>(dir + "/attention.safetensors", mha);
  io::write_safetensors(dir + "/attention_io.safetensors", d.views,
                        {{"batch", std::to_string(batch)}, {"heads", "2"}, {"causal", "0"}});
}

template <class Module>
void dump_self(const std::string& dir, const std::string& name, Module& model, Index batch, Index t,
               Index width, bool causal, const BoolRows* keep, std::mt19937_64& rng) {
  ad::Graph<double> g;
  auto x = g.input(batch * t, width, ad::GradMode::accumulate);
  nn::AttentionContext ctx{batch, causal};
  if (keep) {
    ctx.key_mask = g.mask(batch, t);
    ctx.key_mask->assign(keep->cast<bool>());
  }
  auto y = model(g, x, ctx);
  Dump d;
  d.add("x", random(batch * t, width, rng));
  d.add("seed", random(batch * t, width, rng));
  x.assign(d.mats[0]);
  x.grad().setZero();
  g.forward();
  g.backward(y, d.mats[1]);
  if (keep) d.add_mask("key_mask", *keep);
  d.add("y", y.value());
  d.add("grad.x", x.grad());
  d.add_grads(nn::parameters<double>(model));
  io::save_checkpoint<double>(dir + "/" + name + ".safetensors", model);
  io::write_safetensors(dir + "/" + name + "_io.safetensors", d.views,
                        {{"batch", std::to_string(batch)}, {"heads", "2"}, {"causal", causal ? "1" : "0"}});
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: %s <output folder>\n", argv[0]);
    return 2;
  }
  const std::string dir = argv[1];
  std::mt19937_64 rng(2026);
  dump_attention(dir, rng);

  nn::TransformerBlock<double, 2> block(8, nn::BlockOptions{24});
  block.reset(rng);
  perturb_norms(block, rng);
  const BoolRows keep = padding(2, 4, {4, 3});
  dump_self(dir, "block", block, 2, 4, 8, true, &keep, rng);

  nn::TransformerStack<double, 2> stack(2, 8, nn::BlockOptions{16});
  stack.reset(rng);
  perturb_norms(stack, rng);
  dump_self(dir, "stack", stack, 2, 5, 8, true, nullptr, rng);
  std::printf("wrote attention, block and stack to %s\n", dir.c_str());
  return 0;
}
