// The C++ half of tests/torch/check_safetensors_interop.py (PyTorch reads what odm writes, odm
// reads what PyTorch writes):
//   safetensors_interop write DIR   trains a small model, saves DIR/odm.safetensors (model +
//                                   AdamW state + metadata) and DIR/odm_values.txt (every tensor
//                                   as "name rows cols" + values), and DIR/odm_kinds.safetensors
//   safetensors_interop check DIR   loads DIR/torch.safetensors into the same model and checks
//                                   the values the script wrote (value k of each tensor is
//                                   ((k * 7 + i) % 17 - 8) / 16 for tensor number i in name order)
#include <cmath>
#include <cstdio>
#include <string>

#include "odm/ad/ops/mse.hpp"
#include "odm/io/checkpoint.hpp"
#include "odm/nn/mlp.hpp"
#include "odm/optim/adam.hpp"

namespace {

using odm::Index;

int write(const std::string& dir) {
  odm::nn::Mlp<float> model({3, 5, 2});
  std::mt19937_64 rng(3);
  model.reset(rng);
  auto params = odm::nn::parameters<float>(model);
  odm::optim::AdamW<float> adam(params, {.lr = 0.01, .weight_decay = 0.01});
  odm::ad::Graph<float> g;
  auto x = g.input(4, 3);
  auto y = g.input(4, 2);
  auto loss = g.let(odm::ad::mse(model(g, x), y));
  x.value().setRandom();
  y.value().setRandom();
  for (int i = 0; i < 3; ++i) {
    g.forward();
    g.backward(loss);
    adam.step();
  }
  odm::io::save_checkpoint<float>(dir + "/odm.safetensors", model, adam,
                                  {{"config", "{\"widths\": [3, 5, 2]}"},
                                   {"note", "quote \" backslash \\ tab \t \xC3\xA9 \xF0\x9F\x98\x80"}});
  std::FILE* out = std::fopen((dir + "/odm_values.txt").c_str(), "w");
  if (!out) return 2;
  auto dump = [&](const std::string& name, const float* v, Index n) {
    std::fprintf(out, "%s 1 %ld\n", name.c_str(), long(n));
    for (Index k = 0; k < n; ++k) std::fprintf(out, k ? " %.9g" : "%.9g", double(v[k]));
    std::fprintf(out, "\n");
  };
  for (std::size_t i = 0; i < params.size(); ++i) {
    dump(params[i].name, params[i].slot->value, params[i].size());
    dump("optim." + params[i].name + ".exp_avg", adam.state(i).exp_avg.data(), params[i].size());
    dump("optim." + params[i].name + ".exp_avg_sq", adam.state(i).exp_avg_sq.data(), params[i].size());
  }
  std::fclose(out);

  const double d[3] = {0.1, -1e300, 5e-324};
  const std::int64_t i64[2] = {-(1LL << 62), 123456789012345LL};
  const std::uint8_t u8[4] = {0, 1, 254, 255};
  const bool b[2] = {true, false};
  const std::int32_t i32 = -7;
  odm::io::write_safetensors(dir + "/odm_kinds.safetensors",
                             {{"f64", odm::io::Dtype::F64, {3, 1}, d},
                              {"i64", odm::io::Dtype::I64, {2}, i64},
                              {"u8", odm::io::Dtype::U8, {2, 2}, u8},
                              {"bool", odm::io::Dtype::BOOL, {2}, b},
                              {"i32_scalar", odm::io::Dtype::I32, {}, &i32},
                              {"empty", odm::io::Dtype::F32, {0, 3}, nullptr}},
                             {{"kind", "dtypes"}});
  std::printf("wrote %s/odm.safetensors, odm_values.txt, odm_kinds.safetensors\n", dir.c_str());
  return 0;
}

int check(const std::string& dir) {
  odm::nn::Mlp<float> model({3, 5, 2});
  const auto meta = odm::io::load_checkpoint<float>(dir + "/torch.safetensors", model);
  auto params = odm::nn::parameters<float>(model);
  std::vector<std::string> names;
  for (auto& p : params) names.push_back(p.name);
  std::sort(names.begin(), names.end());
  int bad = 0;
  for (auto& p : params) {
    const int i = int(std::find(names.begin(), names.end(), p.name) - names.begin());
    for (Index k = 0; k < p.size(); ++k) {
      const float want = float((k * 7 + i) % 17 - 8) / 16.0f;
      if (p.slot->value[k] != want && bad++ < 5)
        std::printf("%s[%ld] = %g, expected %g\n", p.name.c_str(), long(k), double(p.slot->value[k]),
                    double(want));
    }
  }
  const auto it = meta.find("written_by");
  if (it == meta.end() || it->second != "torch \xC3\xA9") {
    std::printf("metadata 'written_by' missing or wrong\n");
    ++bad;
  }
  std::printf("checked %zu tensors from %s/torch.safetensors: %s\n", params.size(), dir.c_str(),
              bad ? "MISMATCH" : "all values equal");
  return bad ? 1 : 0;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 3 || (std::string(argv[1]) != "write" && std::string(argv[1]) != "check")) {
    std::fprintf(stderr, "usage: safetensors_interop write|check DIR\n");
    return 2;
  }
  try {
    return std::string(argv[1]) == "write" ? write(argv[2]) : check(argv[2]);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "safetensors_interop: %s\n", e.what());
    return 1;
  }
}
