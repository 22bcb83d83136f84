// PPO settings as text: "key = value" lines (# comments), the format of `odm train --config`
// files and of the config stored in every checkpoint, so a run can be rebuilt exactly.
#pragma once

#include <cmath>
#include <functional>
#include <map>
#include <sstream>
#include <stdexcept>
#include <string>
#include <type_traits>

#include "odm/core/error.hpp"
#include "odm/io/durable_file.hpp"
#include "odm/rl/ppo_config.hpp"

namespace odm::examples {

namespace detail {
// One table of every setting: name -> (read from text, write as text).
struct Field {
  std::function<void(rl::PpoConfig&, const std::string&)> read;
  std::function<std::string(const rl::PpoConfig&)> write;
};

inline double to_number(const std::string& key, const std::string& v) {
  char* end = nullptr;
  const double x = std::strtod(v.c_str(), &end);
  if (v.empty() || end != v.c_str() + v.size())
    throw std::invalid_argument(key + ": '" + printable(v) + "' is not a number");
  return x;
}
inline bool to_bool(const std::string& key, const std::string& v) {
  if (v == "true" || v == "1") return true;
  if (v == "false" || v == "0") return false;
  throw std::invalid_argument(key + ": '" + printable(v) + "' is not true/false");
}
inline std::string text(double x) {
  std::ostringstream os;
  os.precision(17);
  os << x;
  return os.str();
}

inline const std::map<std::string, Field>& fields() {
  using C = rl::PpoConfig;
  static const std::map<std::string, Field> f = [] {
    std::map<std::string, Field> m;
    auto real = [&](const std::string& k, double C::*member) {
      m[k] = {[k, member](C& c, const std::string& v) { c.*member = to_number(k, v); },
              [member](const C& c) { return text(c.*member); }};
    };
    auto loss_real = [&](const std::string& k, double rl::PpoLossOptions::*member) {
      m[k] = {[k, member](C& c, const std::string& v) { c.loss.*member = to_number(k, v); },
              [member](const C& c) { return text(c.loss.*member); }};
    };
    auto flag = [&](const std::string& k, bool C::*member) {
      m[k] = {[k, member](C& c, const std::string& v) { c.*member = to_bool(k, v); },
              [member](const C& c) { return std::string(c.*member ? "true" : "false"); }};
    };
    // A whole number in [1, hi], checked before the cast (a double beyond int's range is UB).
    auto count = [&](const std::string& k, auto C::*member, double hi) {
      m[k] = {[k, member, hi](C& c, const std::string& v) {
                const double x = to_number(k, v);
                if (!(x >= 1 && x <= hi) || x != std::floor(x))
                  throw std::invalid_argument(k + ": '" + printable(v) + "' is not a whole number in [1, " +
                                              text(hi) + "]");
                c.*member = static_cast<std::remove_reference_t<decltype(c.*member)>>(x);
              },
              [member](const C& c) { return std::to_string(c.*member); }};
    };
    count("steps_per_env", &C::steps_per_env, 1e8);
    count("minibatch", &C::minibatch, 1e9);
    count("epochs", &C::epochs, 1e6);
    real("lr", &C::lr);
    flag("anneal_lr", &C::anneal_lr);
    real("gamma", &C::gamma);
    real("lambda", &C::lambda);
    loss_real("clip", &rl::PpoLossOptions::clip);
    loss_real("clip_value", &rl::PpoLossOptions::clip_value);
    loss_real("kl_coef", &rl::PpoLossOptions::kl_coef);
    loss_real("actor_coef", &rl::PpoLossOptions::actor_coef);
    loss_real("critic_coef", &rl::PpoLossOptions::critic_coef);
    loss_real("entropy_coef", &rl::PpoLossOptions::entropy_coef);
    flag("normalize_advantage", &C::normalize_advantage);
    real("max_grad_norm", &C::max_grad_norm);
    real("target_kl", &C::target_kl);
    real("adam_eps", &C::adam_eps);
    real("weight_decay", &C::weight_decay);
    flag("normalize_observations", &C::normalize_observations);
    flag("normalize_rewards", &C::normalize_rewards);
    real("normalization_clip", &C::normalization_clip);
    return m;
  }();
  return f;
}
}  // namespace detail

// Every setting, one "key = value" line each (reading it back gives the same settings).
inline std::string config_to_text(const rl::PpoConfig& c) {
  std::string out = "# settings of preset '" + c.preset_name + "'\n";
  for (const auto& [k, f] : detail::fields()) out += k + " = " + f.write(c) + "\n";
  return out;
}

// The first setting in which a and b differ, as "gamma is 0.99 here, 0.9 in the run", or "".
inline std::string first_difference(const rl::PpoConfig& a, const rl::PpoConfig& b) {
  for (const auto& [k, f] : detail::fields())
    if (f.write(a) != f.write(b)) return k + " is " + f.write(a) + " here, " + f.write(b) + " in the run";
  return {};
}

// Starts from `base` (or from the preset a "preset = ..." line names, which must come first)
// and applies each line; an unknown key or bad value names the source and line.
inline rl::PpoConfig config_from_text(const std::string& text, const std::string& source,
                                      rl::PpoConfig base) {
  std::istringstream in(text);
  std::string line;
  int number = 0;
  bool seen_setting = false;
  std::map<std::string, int> seen;  // key -> line: a key given twice is an error, not "last wins"
  if (const auto nul = text.find('\0'); nul != std::string::npos)
    throw std::invalid_argument(source + ": a NUL byte at offset " + std::to_string(nul) +
                                " (settings are text)");
  while (std::getline(in, line)) {
    ++number;
    const std::string where = source + ":" + std::to_string(number) + ": ";
    if (const auto hash = line.find('#'); hash != std::string::npos) line.resize(hash);
    auto trim = [](std::string s) {
      const auto b = s.find_first_not_of(" \t\r"), e = s.find_last_not_of(" \t\r");
      return b == std::string::npos ? std::string() : s.substr(b, e - b + 1);
    };
    line = trim(line);
    if (line.empty()) continue;
    const auto eq = line.find('=');
    if (eq == std::string::npos)
      throw std::invalid_argument(where + "expected 'key = value', got '" + printable(line) + "'");
    const std::string key = trim(line.substr(0, eq)), value = trim(line.substr(eq + 1));
    try {
      if (const auto [at, fresh] = seen.emplace(key, number); !fresh)
        throw std::invalid_argument("'" + printable(key) + "' is given twice (first on line " +
                                    std::to_string(at->second) + ")");
      if (key == "preset") {
        if (seen_setting) throw std::invalid_argument("preset must come before other settings");
        base = rl::ppo_preset(value);
        continue;
      }
      const auto it = detail::fields().find(key);
      if (it == detail::fields().end()) {
        std::string known;
        for (const auto& [k, f] : detail::fields()) known += (known.empty() ? "" : ", ") + k;
        throw std::invalid_argument("unknown setting '" + printable(key) + "' (known: preset, " + known + ")");
      }
      it->second.read(base, value);
      seen_setting = true;
    } catch (const std::invalid_argument& e) {
      throw std::invalid_argument(where + e.what());
    }
  }
  if (seen_setting) base.preset_name += " + " + source;  // results must say what produced them
  base.validate();
  return base;
}

inline rl::PpoConfig config_from_file(const std::string& path, rl::PpoConfig base) {
  return config_from_text(io::read_text_file(path, "--config", 1 << 20), path, std::move(base));
}

}  // namespace odm::examples
