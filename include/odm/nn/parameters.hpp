// What one does to a module's parameters by name: initialise, count, freeze, zero gradients.
//
// Names are the dotted paths of nn/module.hpp ("blocks.0.attn.q.weight"). Every pattern or prefix
// a caller gives must match at least one parameter: a typo is an error naming it, never a no-op.
//
//   nn::initialize(policy, rng, {{"*.weight", Init::orthogonal(std::sqrt(2.0))},
//                                {"action.weight", Init::orthogonal(0.01)}, {"*.bias", Init::constant(0)}});
//   nn::freeze(model, "bodies.hopper");
#pragma once

#include <cmath>
#include <cstddef>
#include <initializer_list>
#include <random>
#include <string>
#include <string_view>
#include <vector>

#include "odm/nn/init.hpp"
#include "odm/nn/module.hpp"

namespace odm::nn {

// One way to fill a parameter, as a small value (so rules can be written inline).
struct Init {
  enum class Kind { torch_default, orthogonal, uniform, normal, constant };
  Kind kind = Kind::torch_default;
  double a = 0, b = 0;

  // PyTorch's default for nn.Linear and nn.LayerNorm: a matrix W (out x in) gets
  // U(+-1/sqrt(in)) (kaiming_uniform, a = sqrt 5), a "bias" beside it U(+-1/sqrt(in)); a
  // row-vector "weight" (a gain) 1 and its "bias" 0. Other layers (embeddings) name their own.
  static Init torch_default() { return {Kind::torch_default, 0, 0}; }
  // torch.nn.init.orthogonal_(W, gain).
  static Init orthogonal(double gain = 1.0) { return {Kind::orthogonal, gain, 0}; }
  // U(-bound, +bound).
  static Init uniform(double bound) { return {Kind::uniform, -bound, bound}; }
  static Init uniform(double lo, double hi) { return {Kind::uniform, lo, hi}; }
  static Init normal(double mean, double stddev) { return {Kind::normal, mean, stddev}; }
  static Init constant(double value) { return {Kind::constant, value, 0}; }
};

// A glob over dotted names: '*' matches any run of characters (dots included), the rest is literal.
inline bool name_matches(std::string_view pattern, std::string_view name) {
  std::size_t p = 0, n = 0, star = std::string_view::npos, resume = 0;
  while (n < name.size()) {
    if (p < pattern.size() && pattern[p] == '*') {
      star = p++;
      resume = n;
    } else if (p < pattern.size() && pattern[p] == name[n]) {
      ++p;
      ++n;
    } else if (star != std::string_view::npos) {
      p = star + 1;
      n = ++resume;
    } else {
      return false;
    }
  }
  while (p < pattern.size() && pattern[p] == '*') ++p;
  return p == pattern.size();
}

// "prefix" names a sub-module or parameter: the name itself or anything below it. "" is all.
inline bool under_prefix(std::string_view prefix, std::string_view name) {
  if (prefix.empty() || name == prefix) return true;
  return name.size() > prefix.size() && name.substr(0, prefix.size()) == prefix &&
         name[prefix.size()] == '.';
}

struct InitRule {
  std::string pattern;
  Init init;
};

namespace detail {
struct ParamShape {
  std::string name;
  Index rows, cols;
  bool row_vector;  // the type fixes one row: a bias or a gain, never a layer's weight matrix
};

template <class Module>
std::vector<ParamShape> param_shapes(Module& module) {
  std::vector<ParamShape> out;
  for_each_param(module, [&](const std::string& name, auto& p) {
    out.push_back({name, p.rows(), p.cols(),
                   std::remove_cvref_t<decltype(p)>::RowsAtCompileTime == 1});
  });
  return out;
}

inline double fan_in_bound(Index fan_in) {
  return 1.0 / std::sqrt(double(fan_in > 0 ? fan_in : 1));
}

// What torch's default does to parameter i, as Init::uniform(+-bound) or Init::constant:
//   a matrix "weight" (nn.Linear, out x in)       U(+-1/sqrt(in))
//   a "bias" beside such a weight                 U(+-1/sqrt(in)) of that weight
//   a row-vector "weight" (nn.LayerNorm's gain)   1
//   a "bias" beside a row-vector weight           0
inline Init torch_default_for(const std::vector<ParamShape>& shapes, std::size_t i) {
  const std::string& name = shapes[i].name;
  const std::size_t dot = name.rfind('.');
  const std::string prefix = dot == std::string::npos ? "" : name.substr(0, dot + 1);
  const std::string leaf = name.substr(prefix.size());
  if (!shapes[i].row_vector) return Init::uniform(fan_in_bound(shapes[i].cols));
  if (leaf == "weight") return Init::constant(1.0);
  if (leaf == "bias")
    for (const auto& s : shapes)
      if (s.name == prefix + "weight")
        return s.row_vector ? Init::constant(0.0) : Init::uniform(fan_in_bound(s.cols));
  throw ValueError("odm::nn::initialize: no PyTorch default for '" + name +
                   "' (torch_default knows a matrix weight, and a row-vector weight or bias "
                   "beside a weight)");
}
}  // namespace detail

// Fills every parameter that a rule's pattern matches; where several match, the last rule wins.
// Parameters are filled in declaration order, so a seed reproduces the model. Parameters no rule
// matches keep their values; a rule that matches nothing is an error naming its pattern.
template <class Module>
void initialize(Module& module, std::mt19937_64& rng, const std::vector<InitRule>& rules) {
  const std::vector<detail::ParamShape> shapes = detail::param_shapes(module);
  std::vector<int> chosen(shapes.size(), -1);
  for (std::size_t r = 0; r < rules.size(); ++r) {
    bool any = false;
    for (std::size_t i = 0; i < shapes.size(); ++i)
      if (name_matches(rules[r].pattern, shapes[i].name)) {
        chosen[i] = int(r);
        any = true;
      }
    if (!any)
      throw ValueError("odm::nn::initialize: pattern '" + rules[r].pattern +
                       "' matches no parameter");
  }
  std::vector<Init> plan(shapes.size());  // resolved before any value changes
  for (std::size_t i = 0; i < shapes.size(); ++i)
    if (chosen[i] >= 0) {
      plan[i] = rules[std::size_t(chosen[i])].init;
      if (plan[i].kind == Init::Kind::torch_default) plan[i] = detail::torch_default_for(shapes, i);
    }
  std::size_t i = 0;
  for_each_param(module, [&](const std::string&, auto& p) {
    const std::size_t k = i++;
    if (chosen[k] < 0) return;
    const Init& in = plan[k];
    switch (in.kind) {
      case Init::Kind::torch_default: break;  // resolved above
      case Init::Kind::orthogonal: init::orthogonal(p, in.a, rng); break;
      case Init::Kind::uniform: init::uniform(p, in.a, in.b, rng); break;
      case Init::Kind::normal: init::normal(p, in.a, in.b, rng); break;
      case Init::Kind::constant: init::constant(p, in.a); break;
    }
  });
}

// One initialiser for every parameter of a module (a sub-module: pass model.head).
template <class Module>
void initialize(Module& module, std::mt19937_64& rng, Init init) {
  initialize(module, rng, {{"*", init}});
}

template <class Module>
Index count_parameters(Module& module) {
  Index n = 0;
  for_each_param(module, [&](const std::string&, auto& p) { n += p.size(); });
  return n;
}

template <class Module>
Index count_trainable_parameters(Module& module) {
  Index n = 0;
  for_each_param(module, [&](const std::string&, auto& p) {
    if (!p.frozen()) n += p.size();
  });
  return n;
}

// Freezes (or unfreezes) the parameter or sub-module `prefix` names. A frozen parameter gets no
// gradient from graphs, and optimizers neither move it nor touch its moments or step count.
template <class Module>
void set_frozen(Module& module, std::string_view prefix, bool frozen) {
  bool any = false;
  for_each_param(module, [&](const std::string& name, auto& p) {
    if (under_prefix(prefix, name)) {
      p.set_frozen(frozen);
      any = true;
    }
  });
  if (!any)
    throw ValueError(std::string("odm::nn::") + (frozen ? "freeze" : "unfreeze") + ": '" +
                     std::string(prefix) + "' names no parameter or sub-module");
}
template <class Module>
void freeze(Module& module, std::string_view prefix = {}) {
  set_frozen(module, prefix, true);
}
template <class Module>
void unfreeze(Module& module, std::string_view prefix = {}) {
  set_frozen(module, prefix, false);
}

// Sets every gradient below module to zero (needed only with BackwardOptions::accumulate_params;
// a plain backward overwrites parameter gradients).
template <class Module>
void zero_grad(Module& module) {
  for_each_param(module, [&](const std::string&, auto& p) { p.grad().setZero(); });
}

}  // namespace odm::nn
