// The trainer's settings: one table of every setting `odm train` knows (name, SB3/zoo aliases,
// type, default, allowed values, one line of help, how to read and write it). `--help`,
// `--list-settings`, docs/trainer.md, settings files, flags and the settings stored in every
// checkpoint all come from this table, so none of them can disagree.
//
//   Settings s;                                   // the defaults (preset sb3)
//   s.apply(parse_settings_text(text, "hopper.cfg"), "body file hopper.cfg");
//   s.value("gamma"); s.source("gamma");         // "0.99", "default"
//   stored_text(s)                               // "key = value" lines: PPO and policy settings
//
// Text is "key = value" lines with # comments; a key may be our name or an alias (SB3's
// gae_lambda, batch_size, vf_coef, ...), with '-' or '_'. Every value records where it came from:
// "default", "preset paper", "body file <path>", "config <path>", "flag".
#pragma once

#include <cmath>
#include <functional>
#include <map>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "odm/core/error.hpp"
#include "odm/io/durable_file.hpp"
#include "odm/rl/mlp_actor_critic.hpp"
#include "odm/rl/ppo_config.hpp"

namespace odm::examples {

// What a run is: PPO's settings, the policy's shape, and how the run goes.
struct TrainSettings {
  rl::PpoConfig ppo = defaults_ppo();
  rl::MlpShape policy{};
  long steps = 1'000'000;     // zoo's n_timesteps for the MuJoCo bodies
  long envs = 1;              // SB3's n_envs: 1 copy x 2048 steps = SB3's 2048 samples per update
  long seed = 0;
  long threads = 1;
  long checkpoint_every = 100'000;
  bool keep_checkpoints = false;
  long eval_every = 0;        // 0: no evaluation during training (SB3 has none unless asked)
  long eval_episodes = 5;     // zoo's --eval-episodes
  long eval_seed = 1'000'003; // evaluation copies' own seeds (a run's training seed plus this)

  static rl::PpoConfig defaults_ppo() { return rl::PpoConfig::sb3(); }
};

// Where a setting may be given.
enum class Scope {
  flag_only,  // only on the command line (--out, --resume, --config, ...)
  run,        // flag or settings file; not part of the stored PPO/policy settings
  stored,     // flag or settings file, and stored in checkpoints (odm.config)
};

struct Setting {
  std::string name;                  // ours, with '_' (a flag is --name with '-' or '_')
  std::vector<std::string> aliases;  // SB3's and zoo's names for the same thing
  std::string group;                 // for --help: run, ppo, policy, evaluation
  std::string type;                  // integer, number, switch, text, choice, widths
  std::string allowed;               // "[1, 4096]", "sb3, paper", "true, false", ...
  std::string help;                  // one line
  Scope scope = Scope::stored;
  std::function<void(TrainSettings&, const std::string&)> read;  // throws naming value and range
  std::function<std::string(const TrainSettings&)> write;
  std::string fixed_default;  // a flag-only setting's default as text (it has no write)
};

namespace detail {

// The shortest text that reads back as the same double ("0.0003", not "0.00029999999999999997").
inline std::string number_text(double x) {
  for (int precision = 6; precision <= 17; ++precision) {
    std::ostringstream os;
    os.precision(precision);
    os << x;
    if (precision == 17 || std::strtod(os.str().c_str(), nullptr) == x) return os.str();
  }
  return {};
}
inline std::string trim(std::string s) {
  const auto b = s.find_first_not_of(" \t\r"), e = s.find_last_not_of(" \t\r");
  return b == std::string::npos ? std::string() : s.substr(b, e - b + 1);
}
inline double to_number(const std::string& v) {
  char* end = nullptr;
  const double x = std::strtod(v.c_str(), &end);
  if (v.empty() || end != v.c_str() + v.size()) throw std::invalid_argument("'" + printable(v) + "' is not a number");
  return x;
}
inline double to_real(const std::string& v, double lo, double hi, const std::string& range) {
  const double x = to_number(v);
  if (!(x >= lo && x <= hi)) throw std::invalid_argument("'" + printable(v) + "' is not a number in " + range);
  return x;
}
// Whole numbers; "1e6" is accepted (zoo writes n_timesteps so), checked before any cast.
inline std::string whole_text(double x) {
  return std::abs(x) < 1e15 && x == std::floor(x) ? std::to_string(long(x)) : number_text(x);
}
inline long to_whole(const std::string& v, double lo, double hi) {
  const std::string range = "[" + whole_text(lo) + ", " + whole_text(hi) + "]";
  double x = 0;
  try {
    x = to_number(v);
  } catch (const std::invalid_argument&) {
    throw std::invalid_argument("'" + printable(v) + "' is not a whole number in " + range);
  }
  if (!(x >= lo && x <= hi) || x != std::floor(x))
    throw std::invalid_argument("'" + printable(v) + "' is not a whole number in " + range);
  return long(x);
}
inline bool to_switch(const std::string& v) {
  if (v == "true" || v == "1" || v == "True") return true;
  if (v == "false" || v == "0" || v == "False") return false;
  throw std::invalid_argument("'" + printable(v) + "' is not true or false");
}
inline std::string switch_text(bool b) { return b ? "true" : "false"; }

inline std::vector<Index> to_widths(const std::string& v) {
  std::vector<Index> out;
  std::string item;
  std::istringstream in(v);
  while (std::getline(in, item, ',')) {
    item = trim(item);
    out.push_back(Index(to_whole(item, 1, 65536)));
  }
  if (out.empty()) throw std::invalid_argument("'" + printable(v) + "' names no layer widths");
  return out;
}
inline std::string widths_text(const std::vector<Index>& w) {
  std::string s;
  for (Index x : w) s += (s.empty() ? "" : ",") + std::to_string(x);
  return s;
}
// net_arch: "64,64" (actor and critic alike) or "pi=256,256;vf=256,256" (SB3's dict form).
inline void read_net_arch(rl::MlpShape& shape, const std::string& v) {
  if (v.find('=') == std::string::npos) {
    shape.pi = shape.vf = to_widths(v);
    return;
  }
  bool pi = false, vf = false;
  std::string part;
  std::istringstream in(v);
  while (std::getline(in, part, ';')) {
    part = trim(part);
    if (part.empty()) continue;
    const auto eq = part.find('=');
    const std::string side = eq == std::string::npos ? part : trim(part.substr(0, eq));
    if (eq == std::string::npos || (side != "pi" && side != "vf"))
      throw std::invalid_argument("'" + printable(v) + "': expected widths like 64,64 or pi=256,256;vf=256,256");
    (side == "pi" ? shape.pi : shape.vf) = to_widths(part.substr(eq + 1));
    (side == "pi" ? pi : vf) = true;
  }
  if (!pi || !vf) throw std::invalid_argument("'" + printable(v) + "': give both pi=... and vf=...");
}
inline std::string net_arch_text(const rl::MlpShape& s) {
  if (s.pi == s.vf) return widths_text(s.pi);
  return "pi=" + widths_text(s.pi) + ";vf=" + widths_text(s.vf);
}
inline rl::Activation to_activation(const std::string& v) {
  std::string l;
  for (char c : v) l += char(std::tolower(static_cast<unsigned char>(c)));
  if (l.starts_with("nn.")) l = l.substr(3);  // zoo writes activation_fn=nn.ReLU
  if (l == "tanh") return rl::Activation::tanh;
  if (l == "relu") return rl::Activation::relu;
  throw std::invalid_argument("'" + printable(v) + "' is not an activation (allowed: tanh, relu)");
}

inline std::vector<Setting> make_table() {
  using S = TrainSettings;
  std::vector<Setting> t;
  auto add = [&](Setting s) { t.push_back(std::move(s)); };
  auto ppo_real = [&](std::string name, std::vector<std::string> aliases, double rl::PpoConfig::*m,
                      double lo, double hi, std::string allowed, std::string help) {
    add({name, aliases, "ppo", "number", allowed, help, Scope::stored,
         [m, lo, hi, allowed](S& s, const std::string& v) { s.ppo.*m = to_real(v, lo, hi, allowed); },
         [m](const S& s) { return number_text(s.ppo.*m); }, ""});
  };
  auto loss_real = [&](std::string name, std::vector<std::string> aliases,
                       double rl::PpoLossOptions::*m, double lo, double hi, std::string allowed,
                       std::string help) {
    add({name, aliases, "ppo", "number", allowed, help, Scope::stored,
         [m, lo, hi, allowed](S& s, const std::string& v) { s.ppo.loss.*m = to_real(v, lo, hi, allowed); },
         [m](const S& s) { return number_text(s.ppo.loss.*m); }, ""});
  };
  auto ppo_switch = [&](std::string name, std::vector<std::string> aliases, bool rl::PpoConfig::*m,
                        std::string help) {
    add({name, aliases, "ppo", "switch", "true, false", help, Scope::stored,
         [m](S& s, const std::string& v) { s.ppo.*m = to_switch(v); },
         [m](const S& s) { return switch_text(s.ppo.*m); }, ""});
  };
  auto run_whole = [&](std::string name, std::vector<std::string> aliases, std::string group,
                       long S::*m, double lo, double hi, std::string help) {
    const std::string allowed = "[" + whole_text(lo) + ", " + whole_text(hi) + "]";
    add({name, aliases, group, "integer", allowed, help, Scope::run,
         [m, lo, hi](S& s, const std::string& v) { s.*m = to_whole(v, lo, hi); },
         [m](const S& s) { return std::to_string(s.*m); }, ""});
  };
  constexpr double inf = 1e300;
  const std::string big = "1e10";

  // How the run goes.
  run_whole("steps", {"n_timesteps", "total_timesteps"}, "run", &S::steps, 1, 1e10,
            "environment steps to train for; the run ends at the first iteration boundary at or past it");
  run_whole("envs", {"n_envs"}, "run", &S::envs, 1, 4096,
            "environment copies stepped together (SB3's n_envs); a rollout is envs x steps_per_env samples");
  run_whole("seed", {}, "run", &S::seed, 0, 4.6e18, "seed of the policy's initialisation, the sampling and the environments");
  run_whole("threads", {}, "run", &S::threads, 1, 256, "threads stepping the environment copies and the kernels");
  run_whole("checkpoint_every", {"save_freq"}, "run", &S::checkpoint_every, 1, 1e10,
            "environment steps between checkpoints (at the first iteration boundary past each multiple)");
  add({"keep_checkpoints", {}, "run", "switch", "true, false",
       "also keep checkpoint-<steps>.safetensors at each checkpoint", Scope::run,
       [](S& s, const std::string& v) { s.keep_checkpoints = to_switch(v); },
       [](const S& s) { return switch_text(s.keep_checkpoints); }, ""});

  // Evaluation during training (zoo's EvalCallback).
  run_whole("eval_every", {"eval_freq"}, "evaluation", &S::eval_every, 0, 1e10,
            "environment steps between deterministic evaluations on separate copies (0: none)");
  run_whole("eval_episodes", {"n_eval_episodes"}, "evaluation", &S::eval_episodes, 1, 10000,
            "episodes per evaluation, one copy each, seeded apart from training");

  // PPO.
  add({"steps_per_env", {"n_steps"}, "ppo", "integer", "[1, 1e8]",
       "rollout length of each copy per iteration (SB3's n_steps)", Scope::stored,
       [](S& s, const std::string& v) { s.ppo.steps_per_env = Index(to_whole(v, 1, 1e8)); },
       [](const S& s) { return std::to_string(s.ppo.steps_per_env); }, ""});
  add({"minibatch", {"batch_size"}, "ppo", "integer", "[1, 1e9]", "samples per gradient step (SB3's batch_size)",
       Scope::stored, [](S& s, const std::string& v) { s.ppo.minibatch = Index(to_whole(v, 1, 1e9)); },
       [](const S& s) { return std::to_string(s.ppo.minibatch); }, ""});
  add({"shards", {}, "ppo", "integer", "[1, 4096]",
       "data-parallel shards: equal blocks of the copies, each with its own random stream and an equal share of "
       "every minibatch; mpirun -np N needs a multiple of N (there the default is N), one process with the same "
       "shards gives the same run",
       Scope::stored, [](S& s, const std::string& v) { s.ppo.shards = int(to_whole(v, 1, 4096)); },
       [](const S& s) { return std::to_string(s.ppo.shards); }, ""});
  add({"epochs", {"n_epochs"}, "ppo", "integer", "[1, 1e6]", "passes over each rollout (SB3's n_epochs)",
       Scope::stored, [](S& s, const std::string& v) { s.ppo.epochs = int(to_whole(v, 1, 1e6)); },
       [](const S& s) { return std::to_string(s.ppo.epochs); }, ""});
  ppo_real("lr", {"learning_rate"}, &rl::PpoConfig::lr, 0, 1, "[0, 1]", "Adam's learning rate (SB3's learning_rate)");
  ppo_switch("anneal_lr", {}, &rl::PpoConfig::anneal_lr, "anneal the learning rate linearly to 0 over the run (CleanRL; SB3: constant)");
  ppo_switch("cosine_lr", {}, &rl::PpoConfig::cosine_lr, "MetaMorph's half-cosine learning rate to 0 over the run, after its warm-up (preset metamorph)");
  ppo_real("gamma", {}, &rl::PpoConfig::gamma, 0, 1, "[0, 1]", "discount factor");
  ppo_real("lambda", {"gae_lambda"}, &rl::PpoConfig::lambda, 0, 1, "[0, 1]", "GAE's lambda (SB3's gae_lambda)");
  loss_real("clip", {"clip_range"}, &rl::PpoLossOptions::clip, 0, inf, "> 0", "PPO's ratio clip epsilon (SB3's clip_range)");
  loss_real("clip_value", {"clip_range_vf"}, &rl::PpoLossOptions::clip_value, 0, inf, ">= 0",
            "value-function clip around the rollout's values, 0: off (SB3's clip_range_vf)");
  loss_real("kl_coef", {}, &rl::PpoLossOptions::kl_coef, 0, inf, ">= 0", "weight of a KL penalty to the rollout's policy (the paper's beta), 0: off");
  loss_real("actor_coef", {}, &rl::PpoLossOptions::actor_coef, -inf, inf, "any", "weight of the surrogate term in the minimised loss (the paper's eta_A; -1: PPO's, SB3's)");
  loss_real("critic_coef", {"vf_coef"}, &rl::PpoLossOptions::critic_coef, 0, inf, ">= 0", "weight of the value loss (SB3's vf_coef)");
  loss_real("entropy_coef", {"ent_coef"}, &rl::PpoLossOptions::entropy_coef, -inf, inf, "any", "weight of the entropy bonus (SB3's ent_coef)");
  ppo_switch("normalize_advantage", {}, &rl::PpoConfig::normalize_advantage, "normalise advantages per minibatch (SB3)");
  ppo_real("max_grad_norm", {}, &rl::PpoConfig::max_grad_norm, 0, inf, ">= 0", "global gradient-norm clip, 0: off");
  ppo_real("target_kl", {}, &rl::PpoConfig::target_kl, 0, inf, ">= 0", "end an iteration's epochs once approx_kl > 1.5 target_kl, 0: off");
  ppo_real("adam_eps", {}, &rl::PpoConfig::adam_eps, 1e-300, inf, "> 0", "Adam's epsilon");
  ppo_real("weight_decay", {}, &rl::PpoConfig::weight_decay, 0, inf, ">= 0", "decoupled weight decay (AdamW), 0: Adam");
  ppo_switch("normalize_observations", {"norm_obs"}, &rl::PpoConfig::normalize_observations, "running mean/std normalisation of observations (SB3's VecNormalize)");
  ppo_switch("normalize_rewards", {"norm_reward"}, &rl::PpoConfig::normalize_rewards, "scale rewards by the running std of the discounted return (VecNormalize)");
  ppo_real("normalization_clip", {"clip_obs"}, &rl::PpoConfig::normalization_clip, 1e-300, inf, "> 0", "clip of normalised observations and rewards");

  // The MLP policy's shape (SB3's policy_kwargs).
  add({"net_arch", {}, "policy", "widths", "W,W,... or pi=W,...;vf=W,... (each W in [1, 65536])",
       "hidden layer widths of actor and critic (SB3's net_arch)", Scope::stored,
       [](S& s, const std::string& v) { read_net_arch(s.policy, v); },
       [](const S& s) { return net_arch_text(s.policy); }, ""});
  add({"activation", {"activation_fn"}, "policy", "choice", "tanh, relu", "hidden layers' activation (SB3's activation_fn)",
       Scope::stored, [](S& s, const std::string& v) { s.policy.activation = to_activation(v); },
       [](const S& s) { return std::string(rl::activation_name(s.policy.activation)); }, ""});
  add({"log_std_init", {}, "policy", "number", "[-20, 2]", "initial log standard deviation of the actions",
       Scope::stored, [](S& s, const std::string& v) { s.policy.log_std_init = to_real(v, -20, 2, "[-20, 2]"); },
       [](const S& s) { return number_text(s.policy.log_std_init); }, ""});
  add({"ortho_init", {}, "policy", "switch", "true, false",
       "orthogonal init (gains sqrt 2, 0.01, 1); false: PyTorch's default init", Scope::stored,
       [](S& s, const std::string& v) { s.policy.ortho_init = to_switch(v); },
       [](const S& s) { return switch_text(s.policy.ortho_init); }, ""});
  (void)big;
  return t;
}

// Flag-only settings: the command line's, never in a settings file or a checkpoint's settings.
inline std::vector<Setting> make_flags() {
  auto flag = [](std::string name, std::string type, std::string allowed, std::string dflt, std::string help) {
    Setting s;
    s.name = std::move(name), s.group = "command line", s.type = std::move(type);
    s.allowed = std::move(allowed), s.fixed_default = std::move(dflt), s.help = std::move(help);
    s.scope = Scope::flag_only;
    return s;
  };
  auto collect = [&](std::string name, std::string type, std::string allowed, std::string dflt, std::string help) {
    Setting s = flag(std::move(name), std::move(type), std::move(allowed), std::move(dflt), std::move(help));
    s.group = "collect";
    return s;
  };
  return {
      flag("body", "text", "a body name (the list above)", "reacher2", "the body to train; its settings file, if shipped, is applied"),
      flag("unimal", "text", "a path", "(none)", "train on a Unimal MJCF file instead of --body"),
      flag("task", "text", "flat, vt, obstacles (then :name=value,...)", "flat",
           "a Unimal body's world: flat ground, variable terrain or obstacles, new each episode (docs/design/0054)"),
      flag("preset", "choice", "sb3, paper, metamorph", "sb3", "the defaults under everything else: SB3's PPO, the ODM paper's table or MetaMorph's PPO (--algo metamorph's default)"),
      flag("config", "text", "a path", "(none)", "a settings file applied over the body's (key = value lines)"),
      flag("body_settings", "switch", "true, false", "true", "apply the body's shipped settings file"),
      flag("out", "text", "a path", "runs/<body>", "the run directory (odm collect: the collection's folder, default runs/pioneers/<body>)"),
      flag("resume", "text", "a path", "(none)", "continue the run of this checkpoint, bit for bit (odm collect: the collection folder to continue)"),
      flag("algo", "choice", "ppo, metamorph", "ppo", "the algorithm: PPO with an MLP, or MetaMorph's transformer (--unimal DIR: all its bodies at once)"),
      flag("metamorph_model", "text", "W,L,F[,X]", "128,5,1024", "--algo metamorph: width, layers, feed-forward width[, exteroception width] (MetaMorph's 128,5,1024)"),
      flag("list_settings", "switch", "", "", "print every setting's value in effect and where it came from, then exit"),
      flag("overwrite", "switch", "true, false", "false", "replace the run already in --out (without it, such a run is refused)"),
      flag("help", "switch", "", "", "print this help"),
      flag("help_markdown", "switch", "", "", "print this table as Markdown (docs/trainer.md)"),
      flag("debug_inject_nan", "integer", "[0, 1e12]", "0", "set a parameter to NaN after this iteration (tests the fault path)"),
      // odm collect only (examples/trainer/collect_command.hpp): odm train refuses them.
      collect("level_steps", "integer", "[1, 1e9]", "1000000", "steps in each of the expert, medium and random levels (D4RL: 1M)"),
      collect("snapshot_every", "integer", "[1, 1e10]", "20000", "pioneer steps between kept policy snapshots, the medium level's candidates"),
      collect("snapshot_episodes", "integer", "[1, 10000]", "10", "stochastic episodes evaluating each snapshot and the final policy"),
      collect("minari", "switch", "true, false", "false", "also write each level in Minari's layout (<out>/minari/<level>/data/main_data.hdf5)"),
      collect("debug_kill_at", "integer", "[0, 1e12]", "0", "end the process at once, as kill -9 would, at this numbered point (tests --resume)"),
  };
}

}  // namespace detail

// Every setting, flags first: the table --help, --list-settings and docs/trainer.md print.
inline const std::vector<Setting>& settings_table() {
  static const std::vector<Setting> t = [] {
    std::vector<Setting> all = detail::make_flags();
    for (auto& s : detail::make_table()) all.push_back(std::move(s));
    return all;
  }();
  return t;
}

// "gae-lambda" -> "gae_lambda".
inline std::string key_name(std::string k) {
  for (char& c : k)
    if (c == '-') c = '_';
  return k;
}

// The setting a key (ours or an alias) names, or nullptr.
inline const Setting* find_setting(const std::string& key) {
  const std::string k = key_name(key);
  for (const auto& s : settings_table()) {
    if (s.name == k) return &s;
    for (const auto& a : s.aliases)
      if (a == k) return &s;
  }
  return nullptr;
}

inline std::string known_settings(bool with_flags) {
  std::string known = "preset";
  for (const auto& s : settings_table())
    if (s.scope != Scope::flag_only || (with_flags && s.name != "preset")) known += ", " + s.name;
  return known;
}

// One layer of settings: what a file or the command line gave, in order, by canonical name.
struct SettingsLayer {
  std::string source;  // "body file <path>", "config <path>", "flag"
  struct Entry {
    const Setting* setting;
    std::string key;  // as written
    std::string value;
    int line;         // 0 for flags
  };
  std::vector<Entry> entries;
  std::string preset;  // a "preset = ..." line, applied under everything
};

// Parses "key = value" lines; an unknown key, a flag-only key, a key given twice (by any of its
// names) or a NUL byte is an error naming the source and line.
inline SettingsLayer parse_settings_text(const std::string& text, const std::string& source,
                                         const std::string& layer_name) {
  SettingsLayer layer{layer_name, {}, {}};
  if (const auto nul = text.find('\0'); nul != std::string::npos)
    throw std::invalid_argument(source + ": a NUL byte at offset " + std::to_string(nul) + " (settings are text)");
  std::istringstream in(text);
  std::string line;
  int number = 0;
  std::map<std::string, int> seen;
  while (std::getline(in, line)) {
    ++number;
    const std::string where = source + ":" + std::to_string(number) + ": ";
    if (const auto hash = line.find('#'); hash != std::string::npos) line.resize(hash);
    line = detail::trim(line);
    if (line.empty()) continue;
    const auto eq = line.find('=');
    if (eq == std::string::npos)
      throw std::invalid_argument(where + "expected 'key = value', got '" + printable(line) + "'");
    const std::string key = detail::trim(line.substr(0, eq)), value = detail::trim(line.substr(eq + 1));
    try {
      const Setting* s = key_name(key) == "preset" ? nullptr : find_setting(key);
      const std::string canonical = s ? s->name : key_name(key);
      if (const auto [at, fresh] = seen.emplace(canonical, number); !fresh)
        throw std::invalid_argument("'" + printable(key) + "' is given twice (first on line " +
                                    std::to_string(at->second) + ")");
      if (canonical == "preset") {
        if (seen.size() > 1) throw std::invalid_argument("preset must come before other settings");
        rl::ppo_preset(value);  // named if unknown
        layer.preset = value;
        continue;
      }
      if (!s) throw std::invalid_argument("unknown setting '" + printable(key) + "' (known: " + known_settings(false) + ")");
      if (s->scope == Scope::flag_only)
        throw std::invalid_argument("'" + s->name + "' is a command-line flag only (--" + s->name + ")");
      TrainSettings probe;  // the value is checked here, where its line is known
      try {
        s->read(probe, value);
      } catch (const std::invalid_argument& e) {
        throw std::invalid_argument(printable(key) + ": " + e.what());
      }
      layer.entries.push_back({s, key, value, number});
    } catch (const std::invalid_argument& e) {  // ValueError too
      throw std::invalid_argument(where + e.what());
    }
  }
  return layer;
}

inline SettingsLayer read_settings_file(const std::string& path, const std::string& layer_name,
                                        const char* what) {
  return parse_settings_text(io::read_text_file(path, what, 1 << 20), path, layer_name);
}

// The settings with the source of every value.
class Settings {
 public:
  Settings() { reset("sb3"); }

  // Back to a preset's values (every source "default" or "preset <name>").
  void reset(const std::string& preset) {
    values_ = TrainSettings{};
    values_.ppo = rl::ppo_preset(preset);
    preset_ = preset;
    sources_.clear();
    const TrainSettings plain{};
    for (const auto& s : settings_table())
      if (s.write) sources_[s.name] = s.write(values_) == s.write(plain) ? "default" : "preset " + preset;
    layers_.clear();
  }

  void apply(const SettingsLayer& layer) {
    for (const auto& e : layer.entries) {
      e.setting->read(values_, e.value);
      sources_[e.setting->name] = layer.source;
    }
    if (!layer.entries.empty()) layers_.push_back(layer.source);
  }

  // A resumed run's stored settings (PPO and policy) replace these, from `source`.
  void replace_stored(const TrainSettings& saved, const std::string& source) {
    for (const auto& st : settings_table())
      if (st.scope == Scope::stored) {
        st.read(values_, st.write(saved));
        sources_[st.name] = source;
      }
    values_.ppo.preset_name = saved.ppo.preset_name;
  }
  void set_source(const std::string& name, const std::string& source) { sources_[name] = source; }

  const TrainSettings& values() const { return values_; }
  TrainSettings& values() { return values_; }
  const std::string& preset() const { return preset_; }
  const std::string& source(const std::string& name) const { return sources_.at(name); }
  std::string value(const std::string& name) const { return find_setting(name)->write(values_); }
  // The layers that changed something, in order ("body file ...", "config ...", "flag").
  const std::vector<std::string>& layers() const { return layers_; }

  // Every setting with a value: "name = value  # source" lines (a settings file: it reads back).
  std::string provenance_text() const {
    std::string out = "# settings in effect; after '#': where each value came from\npreset = " + preset_ + "\n";
    for (const auto& s : settings_table()) {
      if (!s.write) continue;
      std::string line = s.name + " = " + s.write(values_);
      line.resize(std::max<std::size_t>(line.size(), 40), ' ');
      out += line + " # " + sources_.at(s.name) + "\n";
    }
    return out;
  }

 private:
  TrainSettings values_;
  std::string preset_;
  std::map<std::string, std::string> sources_;
  std::vector<std::string> layers_;
};

// The PPO and policy settings as "key = value" lines: what a checkpoint stores (odm.config), so a
// run can be rebuilt exactly.
inline std::string stored_text(const TrainSettings& s, const std::string& label) {
  std::string out = "# settings of preset '" + label + "'\n";
  for (const auto& st : settings_table())
    if (st.scope == Scope::stored) out += st.name + " = " + st.write(s) + "\n";
  return out;
}

// A checkpoint's stored settings (older checkpoints lack the policy keys: SB3's 64-64 tanh).
inline TrainSettings settings_from_stored(const std::string& text, const std::string& source) {
  const SettingsLayer layer = parse_settings_text(text, source, "checkpoint " + source);
  TrainSettings s;
  if (!layer.preset.empty()) s.ppo = rl::ppo_preset(layer.preset);
  for (const auto& e : layer.entries)
    if (e.setting->scope == Scope::stored) e.setting->read(s, e.value);
  return s;
}

// The first stored setting in which a and b differ ("gamma is 0.99 here, 0.9 in the run"), or "".
inline std::string first_difference(const TrainSettings& a, const TrainSettings& b) {
  for (const auto& s : settings_table())
    if (s.scope == Scope::stored && s.write(a) != s.write(b))
      return s.name + " is " + s.write(a) + " here, " + s.write(b) + " in the run";
  return {};
}

}  // namespace odm::examples
