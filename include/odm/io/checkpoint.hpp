// Checkpoints: a model's parameters, an optimizer's state and string metadata in one
// safetensors file that PyTorch opens as a state_dict.
//
//   parameters     "<name>"                 (F32 for a float model, F64 for double)
//   optimizer      "optim.<name>.exp_avg", "optim.<name>.exp_avg_sq"     (torch's names)
//                  metadata "optim.kind" (Adam or AdamW), "optim.steps", "optim.<name>.step",
//                  "optim.hyperparameters" (recorded, not restored)
//   your metadata  any other keys (config, normaliser statistics, counters), as strings
//
// A parameter whose type fixes one row (a bias, a LayerNorm gain) is stored 1-D, as PyTorch
// holds it; every other parameter is [rows, cols]. Loading validates the whole file against the
// model (and optimizer) first and copies only when everything fits, so on any error the model is
// untouched; the error names the first missing, extra, mis-typed or mis-shaped tensor.
// dtype: a tensor must have the model's dtype; LoadOptions::convert_dtype allows F32 <-> F64
// (rounding to float where it narrows) for moving between a double and a float model.
#pragma once

#include <charconv>
#include <cmath>
#include <concepts>
#include <map>
#include <string>
#include <unordered_set>
#include <vector>

#include "odm/io/safetensors.hpp"
#include "odm/nn/module.hpp"

namespace odm::io {

using Metadata = std::map<std::string, std::string>;

struct LoadOptions {
  bool convert_dtype = false;  // accept F64 for a float model and F32 for a double one
  bool allow_extra = false;    // ignore tensors that are not the model's parameters
  bool allow_non_finite = false;  // load NaN or infinite values (by default: refused, named)
};

inline constexpr std::string_view kOptimPrefix = "optim.";

// What a checkpoint needs from an optimizer (optim::Adam and optim::AdamW have it).
template <class O>
concept CheckpointableOptimizer = requires(O& o, const O& c) {
  { O::kind } -> std::convertible_to<std::string_view>;
  c.params();
  c.options();
  c.state(std::size_t{0});
  { c.steps() } -> std::convertible_to<long>;
  o.restore_steps(0L);
};

// Numbers as metadata text (normaliser statistics, counters): shortest form that reads back
// exactly, separated by spaces.
inline std::string encode_numbers(const std::vector<double>& values) {
  std::string out;
  char buf[32];
  for (std::size_t i = 0; i < values.size(); ++i) {
    const auto r = std::to_chars(buf, buf + sizeof buf, values[i]);
    if (i) out.push_back(' ');
    out.append(buf, r.ptr);
  }
  return out;
}

// The numbers under metadata[key]; CheckpointError naming the key if it is missing or malformed.
inline std::vector<double> decode_numbers(const Metadata& metadata, const std::string& key) {
  const auto it = metadata.find(key);
  if (it == metadata.end()) throw CheckpointError("checkpoint metadata has no key '" + key + "'");
  std::vector<double> out;
  const std::string& s = it->second;
  std::size_t at = 0;
  while (at < s.size()) {
    if (s[at] == ' ') {
      ++at;
      continue;
    }
    double v = 0;
    const auto r = std::from_chars(s.data() + at, s.data() + s.size(), v);
    if (r.ec != std::errc() || (r.ptr != s.data() + s.size() && *r.ptr != ' '))
      throw CheckpointError("checkpoint metadata '" + key + "': not a list of numbers at character " +
                            std::to_string(at));
    out.push_back(v);
    at = std::size_t(r.ptr - s.data());
  }
  return out;
}

namespace detail {

template <class S>
std::vector<std::uint64_t> stored_shape(const nn::NamedParam<S>& p) {
  if (p.row_vector) return {std::uint64_t(p.slot->cols)};
  return {std::uint64_t(p.slot->rows), std::uint64_t(p.slot->cols)};
}

inline bool starts_with(std::string_view s, std::string_view prefix) {
  return s.substr(0, prefix.size()) == prefix;
}

inline long parse_count(const SafetensorsFile& f, const std::string& key) {
  const std::string* v = f.find_metadata(key);
  if (!v) throw CheckpointError(f.source() + ": metadata '" + key + "' is missing");
  long n = 0;
  if (v->empty() || v->size() > 18) n = -1;
  for (char c : *v) n = (n < 0 || c < '0' || c > '9') ? -1 : n * 10 + (c - '0');
  if (n < 0)
    throw CheckpointError(f.source() + ": metadata '" + key + "' is '" + *v +
                          "', not a step count");
  return n;
}

// The index of t's first NaN or infinity (t is F32 or F64), or -1.
inline std::int64_t first_non_finite(const SafetensorsFile& f, const TensorInfo& t) {
  const auto d = f.data(t);
  const std::size_t size = t.dtype == Dtype::F32 ? 4 : 8;
  for (std::size_t i = 0; i < d.size() / size; ++i) {
    double v;
    if (size == 4) {
      float x;
      std::memcpy(&x, d.data() + 4 * i, 4);
      v = x;
    } else {
      std::memcpy(&v, d.data() + 8 * i, 8);
    }
    if (!std::isfinite(v)) return std::int64_t(i);
  }
  return -1;
}

// A tensor the loader will copy into `count` values at `out`, once all are validated.
template <class S>
struct Copy {
  const TensorInfo* tensor;
  S* out;
};

template <class S>
const TensorInfo& expect_tensor(const SafetensorsFile& f, const std::string& name,
                                const std::vector<std::uint64_t>& shape, const LoadOptions& o,
                                const char* what) {
  const TensorInfo* t = f.find(name);
  constexpr Dtype want = dtype_of<S>();
  if (!t)
    throw CheckpointError(f.source() + ": missing tensor '" + name + "' (" + what + ", " +
                          std::string(dtype_name(want)) + " " + shape_text(shape) + ")");
  const bool convertible = o.convert_dtype && (t->dtype == Dtype::F32 || t->dtype == Dtype::F64);
  if (t->dtype != want && !convertible)
    throw CheckpointError(f.source() + ": tensor '" + name + "' is " +
                          std::string(dtype_name(t->dtype)) + ", the " + what + " holds " +
                          std::string(dtype_name(want)) +
                          (t->dtype == Dtype::F32 || t->dtype == Dtype::F64
                               ? " (LoadOptions::convert_dtype converts F32 <-> F64)"
                               : ""));
  if (t->shape != shape)
    throw CheckpointError(f.source() + ": tensor '" + name + "' has shape " + shape_text(t->shape) +
                          ", the " + what + " expects " + shape_text(shape));
  if (!o.allow_non_finite)  // found here, not later as a NaN action or loss
    if (const std::int64_t i = first_non_finite(f, *t); i >= 0)
      throw CheckpointError(f.source() + ": tensor '" + name + "' holds a NaN or infinity (element " +
                            std::to_string(i) + "); LoadOptions::allow_non_finite loads it anyway");
  return *t;
}

template <class S>
void copy_converting(const SafetensorsFile& f, const TensorInfo& t, S* out) {
  const auto d = f.data(t);
  if (t.dtype == dtype_of<S>()) {
    if (!d.empty()) std::memcpy(out, d.data(), d.size());
  } else if (t.dtype == Dtype::F32) {
    for (std::size_t i = 0; i < d.size() / 4; ++i) {
      float v;
      std::memcpy(&v, d.data() + 4 * i, 4);
      out[i] = S(v);
    }
  } else {
    for (std::size_t i = 0; i < d.size() / 8; ++i) {
      double v;
      std::memcpy(&v, d.data() + 8 * i, 8);
      out[i] = S(v);
    }
  }
}

template <class S, class Optimizer>
void save_impl(const std::string& path, const std::vector<nn::NamedParam<S>>& params,
               const Optimizer* opt, const Metadata& metadata) {
  std::vector<TensorView> tensors;
  MetadataEntries meta;
  for (const auto& [k, v] : metadata) {
    if (starts_with(k, kOptimPrefix))
      throw ValueError("odm::io::save_checkpoint: metadata key '" + k +
                       "' uses the reserved prefix 'optim.'");
    meta.emplace_back(k, v);
  }
  for (const auto& p : params) {
    if (starts_with(p.name, kOptimPrefix))
      throw ValueError("odm::io::save_checkpoint: parameter name '" + p.name +
                       "' uses the reserved prefix 'optim.'");
    tensors.push_back({p.name, dtype_of<S>(), stored_shape(p), p.slot->value});
  }
  if constexpr (!std::is_same_v<Optimizer, void>) {
    meta.emplace_back("optim.kind", Optimizer::kind);
    meta.emplace_back("optim.steps", std::to_string(opt->steps()));
    // recorded for people, not restored: the code that builds the optimizer owns them
    const auto& h = opt->options();
    meta.emplace_back("optim.hyperparameters",
                      "lr " + encode_numbers({h.lr}) + " beta1 " + encode_numbers({h.beta1}) +
                          " beta2 " + encode_numbers({h.beta2}) + " eps " + encode_numbers({h.eps}) +
                          " weight_decay " + encode_numbers({h.weight_decay}));
    const auto& ps = opt->params();
    for (std::size_t i = 0; i < ps.size(); ++i) {
      const auto& st = opt->state(i);
      const std::string base = std::string(kOptimPrefix) + ps[i].name;
      tensors.push_back({base + ".exp_avg", dtype_of<S>(), stored_shape(ps[i]), st.exp_avg.data()});
      tensors.push_back({base + ".exp_avg_sq", dtype_of<S>(), stored_shape(ps[i]), st.exp_avg_sq.data()});
      meta.emplace_back(base + ".step", std::to_string(st.step));
    }
  }
  write_safetensors(path, tensors, meta);
}

template <class S, class Optimizer>
Metadata load_impl(const SafetensorsFile& f, const std::vector<nn::NamedParam<S>>& params,
                   Optimizer* opt, const LoadOptions& o) {
  std::vector<Copy<S>> copies;
  for (const auto& p : params)
    copies.push_back({&expect_tensor<S>(f, p.name, stored_shape(p), o, "model"), p.slot->value});

  struct Restore {
    std::size_t index;
    long step;
    const TensorInfo *m, *v;
  };
  std::vector<Restore> restores;
  long steps = 0;
  if constexpr (!std::is_same_v<Optimizer, void>) {
    const std::string* kind = f.find_metadata("optim.kind");
    if (!kind) throw CheckpointError(f.source() + ": holds no optimizer state (metadata 'optim.kind')");
    if (*kind != Optimizer::kind)
      throw CheckpointError(f.source() + ": optimizer state is " + *kind + ", the optimizer is " +
                            Optimizer::kind);
    steps = parse_count(f, "optim.steps");
    const auto& ps = opt->params();
    for (std::size_t i = 0; i < ps.size(); ++i) {
      const std::string base = std::string(kOptimPrefix) + ps[i].name;
      const auto shape = stored_shape(ps[i]);
      restores.push_back({i, parse_count(f, base + ".step"),
                          &expect_tensor<S>(f, base + ".exp_avg", shape, o, "optimizer"),
                          &expect_tensor<S>(f, base + ".exp_avg_sq", shape, o, "optimizer")});
    }
  }
  if (!o.allow_extra) {
    std::unordered_set<std::string_view> expected;
    for (const Copy<S>& c : copies) expected.insert(c.tensor->name);
    for (const Restore& r : restores) {
      expected.insert(r.m->name);
      expected.insert(r.v->name);
    }
    for (const TensorInfo& t : f.tensors()) {
      const bool optim = starts_with(t.name, kOptimPrefix);
      if (optim && std::is_same_v<Optimizer, void>) continue;  // loading the model alone
      if (!expected.count(t.name))
        throw CheckpointError(f.source() + ": unexpected tensor '" + t.name + "' (not a" +
                              (optim ? "n optimizer state of this optimizer" : " parameter of this model") +
                              "; LoadOptions::allow_extra ignores it)");
    }
  }

  // Everything fits: copy.
  for (const Copy<S>& c : copies) copy_converting(f, *c.tensor, c.out);
  if constexpr (!std::is_same_v<Optimizer, void>) {
    std::vector<S> m, v;
    for (const Restore& r : restores) {
      m.resize(std::size_t(r.m->numel()));
      v.resize(std::size_t(r.v->numel()));
      copy_converting(f, *r.m, m.data());
      copy_converting(f, *r.v, v.data());
      opt->restore_state(r.index, r.step, m.data(), v.data());
    }
    opt->restore_steps(steps);
  }
  Metadata out;
  for (const auto& [k, v] : f.metadata())
    if (!starts_with(k, kOptimPrefix)) out.emplace(k, v);
  return out;
}

}  // namespace detail

// Saves every parameter of model (named as nn::parameters names them) and the metadata.
template <class S, class Module>
void save_checkpoint(const std::string& path, Module& model, const Metadata& metadata = {}) {
  detail::save_impl<S, void>(path, nn::parameters<S>(model), nullptr, metadata);
}
// ... and the optimizer's state, by its parameters' names.
template <class S, class Module, CheckpointableOptimizer Optimizer>
void save_checkpoint(const std::string& path, Module& model, const Optimizer& optimizer,
                     const Metadata& metadata = {}) {
  detail::save_impl<S, Optimizer>(path, nn::parameters<S>(model), &optimizer, metadata);
}

// Loads into model (validating everything first); returns the caller's metadata.
template <class S, class Module>
Metadata load_checkpoint(const SafetensorsFile& file, Module& model, const LoadOptions& options = {}) {
  return detail::load_impl<S, void>(file, nn::parameters<S>(model), nullptr, options);
}
template <class S, class Module, CheckpointableOptimizer Optimizer>
Metadata load_checkpoint(const SafetensorsFile& file, Module& model, Optimizer& optimizer,
                         const LoadOptions& options = {}) {
  return detail::load_impl<S, Optimizer>(file, nn::parameters<S>(model), &optimizer, options);
}
template <class S, class Module>
Metadata load_checkpoint(const std::string& path, Module& model, const LoadOptions& options = {}) {
  return load_checkpoint<S>(SafetensorsFile::read(path), model, options);
}
template <class S, class Module, CheckpointableOptimizer Optimizer>
Metadata load_checkpoint(const std::string& path, Module& model, Optimizer& optimizer,
                         const LoadOptions& options = {}) {
  return load_checkpoint<S>(SafetensorsFile::read(path), model, optimizer, options);
}

}  // namespace odm::io
