// `odm pretrain`'s settings: one table of keys (name, default per preset, allowed values, help)
// that reads the config file, the flags and the copy stored in every checkpoint, and writes
// --help, so none of them can disagree; plus the curriculum's stages, which only a config file
// gives:
//
//   preset = default              # or paper: what the table's defaults come from
//   lr = 3e-4                     # any key of the table
//   [stage hopper]                # a stage: the body family whose modules it trains
//   budget = 200000 samples       # or "3 epochs"
//   dataset = hopper-expert.hdf5 expert            # path (relative to this file), pioneer level
//   dataset = hopper-medium.hdf5 medium env=hopper # env: the body `odm eval` plays it on
//                                                  # (default: the body name in the file)
#pragma once

#include <cmath>
#include <filesystem>
#include <functional>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "odm/core/error.hpp"
#include "odm/io/durable_file.hpp"
#include "odm/model/config.hpp"
#include "odm/pretrain/curriculum.hpp"

namespace odm::examples {

struct PretrainDatasetEntry {
  std::string path, level, env;
};
struct PretrainStageEntry {
  std::string family;
  pretrain::Budget budget;
  std::vector<PretrainDatasetEntry> datasets;
};

struct PretrainSettings {
  std::string preset = "default";
  std::string model_preset = "small";
  model::ModelConfig model;
  long batch = 32;
  double lr = 3e-4, min_lr = 3e-5, weight_decay = 0.01, clip = 1.0, eta_i = 1.0, eta_p = 0.1;
  std::string schedule = "cosine";
  long warmup = 200;
  long seed = 0, rotate_every = 50;
  bool paper_order = true, expert_first = true, curriculum = true;
  double validation_fraction = 0.05;
  long validation_batches = 8, validate_every = 500, checkpoint_every = 500, log_every = 10;
  long shards = 1;  // micro-batches per batch; under mpirun -np R: R unless given (docs/design/0048)
  std::vector<PretrainStageEntry> stages;
};

// The model sizes `small` (the default preset's: a quarter of the paper's width per layer, so a
// curriculum fits this machine's 2 cores) beside odm::model's paper and code presets.
inline model::ModelConfig pretrain_model_preset(const std::string& name) {
  if (name == "small") {
    model::ModelConfig c = model::paper_preset();
    c.preset = "small";
    c.width = 64;
    c.encoder_layers = 2;
    c.encoder_ffn = 256;
    c.time_layers = 2;
    c.time_ffn = 256;
    // The tuned default's choice, kept from before acting knew episode steps (docs/design/0071).
    c.timestep_origin = model::TimestepOrigin::window;
    return c;
  }
  if (name == "tiny") {  // the paper's structure at toy sizes: tests and a first try in seconds
    model::ModelConfig c = model::paper_preset();
    c.preset = "tiny";
    c.width = 16;
    c.encoder_layers = 1;
    c.encoder_ffn = 32;
    c.time_layers = 1;
    c.time_ffn = 32;
    c.window = 4;
    c.timestep_origin = model::TimestepOrigin::window;
    return c;
  }
  if (name == "paper" || name == "code") return model::preset(name);
  throw std::invalid_argument("model: unknown model preset '" + printable(name) + "' (known: small, tiny, paper, code)");
}

// The two presets: `paper` is the paper's table (its model, lr 1e-5, AdamW wd 0.01; the paper
// names no schedule, batch or clipping: constant lr, batch 64, clip 1.0 here); `default` is the
// small model at a higher lr with warm-up and cosine decay (docs/pretraining.md says what it
// was chosen from).
inline PretrainSettings pretrain_preset(const std::string& name) {
  PretrainSettings s;
  if (name == "default") {
  } else if (name == "paper") {
    s.preset = "paper";
    s.model_preset = "paper";
    s.batch = 64;
    s.lr = 1e-5;
    s.min_lr = 1e-5;
    s.schedule = "constant";
    s.warmup = 0;
  } else {
    throw std::invalid_argument("preset: unknown pretraining preset '" + printable(name) + "' (known: default, paper)");
  }
  s.model = pretrain_model_preset(s.model_preset);
  return s;
}

struct PretrainKey {
  std::string name, allowed, help;
  std::function<void(PretrainSettings&, const std::string&)> read;
  std::function<std::string(const PretrainSettings&)> write;
};

namespace pretrain_detail {
inline std::string shortest(double x) {
  for (int p = 6; p <= 17; ++p) {
    std::ostringstream os;
    os.precision(p);
    os << x;
    if (p == 17 || std::strtod(os.str().c_str(), nullptr) == x) return os.str();
  }
  return {};
}
inline double real_in(const std::string& key, const std::string& v, double lo, double hi, bool open_lo = false) {
  char* end = nullptr;
  const double x = std::strtod(v.c_str(), &end);
  if (v.empty() || end != v.c_str() + v.size() || !std::isfinite(x) || x < lo || x > hi || (open_lo && x == lo))
    throw std::invalid_argument(key + ": '" + printable(v) + "' is not a number in " + (open_lo ? "(" : "[") +
                                shortest(lo) + ", " + shortest(hi) + "]");
  return x;
}
inline long whole_in(const std::string& key, const std::string& v, long lo, long hi) {
  char* end = nullptr;
  const long x = std::strtol(v.c_str(), &end, 10);
  if (v.empty() || end != v.c_str() + v.size() || x < lo || x > hi)
    throw std::invalid_argument(key + ": '" + printable(v) + "' is not a whole number in [" + std::to_string(lo) +
                                ", " + std::to_string(hi) + "]");
  return x;
}
inline bool switch_of(const std::string& key, const std::string& v) {
  if (v == "true" || v == "1") return true;
  if (v == "false" || v == "0") return false;
  throw std::invalid_argument(key + ": '" + printable(v) + "' is not true or false");
}
inline std::string trim(const std::string& s) {
  const auto a = s.find_first_not_of(" \t\r"), b = s.find_last_not_of(" \t\r");
  return a == std::string::npos ? "" : s.substr(a, b - a + 1);
}
}  // namespace pretrain_detail

inline const std::vector<PretrainKey>& pretrain_keys() {
  using namespace pretrain_detail;
  auto real = [](const char* k, double PretrainSettings::*f, double lo, double hi, bool open_lo, const char* help) {
    return PretrainKey{k, std::string(open_lo ? "(" : "[") + shortest(lo) + ", " + shortest(hi) + "]", help,
                       [=](PretrainSettings& s, const std::string& v) { s.*f = real_in(k, v, lo, hi, open_lo); },
                       [=](const PretrainSettings& s) { return shortest(s.*f); }};
  };
  auto whole = [](const char* k, long PretrainSettings::*f, long lo, long hi, const char* help) {
    return PretrainKey{k, "[" + std::to_string(lo) + ", " + std::to_string(hi) + "]", help,
                       [=](PretrainSettings& s, const std::string& v) { s.*f = whole_in(k, v, lo, hi); },
                       [=](const PretrainSettings& s) { return std::to_string(s.*f); }};
  };
  auto flag = [](const char* k, bool PretrainSettings::*f, const char* help) {
    return PretrainKey{k, "true, false", help, [=](PretrainSettings& s, const std::string& v) { s.*f = switch_of(k, v); },
                       [=](const PretrainSettings& s) { return std::string(s.*f ? "true" : "false"); }};
  };
  static const std::vector<PretrainKey> keys = {
      {"model", "small, tiny, paper, code", "model sizes (docs/model.md; small: e 64, 2 x 256 encoder and time layers; tiny: e 16, 1 x 32, T_w 4)",
       [](PretrainSettings& s, const std::string& v) {
         s.model = pretrain_model_preset(v);  // applied before layout, prompt and timesteps (resolve_pretrain_settings)
         s.model_preset = v;
       },
       [](const PretrainSettings& s) { return s.model_preset; }},
      {"layout", "interleaved, step_tokens", "token layout: the paper's interleaved or the public code's step tokens",
       [](PretrainSettings& s, const std::string& v) {
         if (v == "interleaved") s.model.layout = model::Layout::interleaved;
         else if (v == "step_tokens") s.model.layout = model::Layout::step_tokens;
         else throw std::invalid_argument("layout: '" + printable(v) + "' (known: interleaved, step_tokens)");
       },
       [](const PretrainSettings& s) { return std::string(model::layout_name(s.model.layout)); }},
      {"prompt", "true, false", "the morphology prompt token (--no-prompt: false)",
       [](PretrainSettings& s, const std::string& v) { s.model.prompt = switch_of("prompt", v); },
       [](const PretrainSettings& s) { return std::string(s.model.prompt ? "true" : "false"); }},
      {"timesteps", "episode, window",
       "where the timestep embedding counts from: the step within the episode (the paper's) or the "
       "window's first step (small and tiny models); acting follows what the checkpoint says (docs/design/0071)",
       [](PretrainSettings& s, const std::string& v) {
         if (v == "episode") s.model.timestep_origin = model::TimestepOrigin::episode;
         else if (v == "window") s.model.timestep_origin = model::TimestepOrigin::window;
         else throw std::invalid_argument("timesteps: '" + printable(v) + "' (known: episode, window)");
       },
       [](const PretrainSettings& s) { return std::string(model::timestep_origin_name(s.model.timestep_origin)); }},
      whole("batch", &PretrainSettings::batch, 1, 4096, "windows of T_w steps per batch"),
      real("lr", &PretrainSettings::lr, 0, 1, true, "peak learning rate (AdamW)"),
      {"schedule", "constant, cosine", "learning-rate schedule over the whole run (cosine: linear warm-up, then to min_lr)",
       [](PretrainSettings& s, const std::string& v) {
         if (v != "constant" && v != "cosine")
           throw std::invalid_argument("schedule: '" + printable(v) + "' (known: constant, cosine)");
         s.schedule = v;
       },
       [](const PretrainSettings& s) { return s.schedule; }},
      whole("warmup", &PretrainSettings::warmup, 0, 1L << 40, "batches of linear warm-up (cosine; at most a tenth of the run)"),
      real("min_lr", &PretrainSettings::min_lr, 0, 1, false, "the cosine schedule's floor"),
      real("weight_decay", &PretrainSettings::weight_decay, 0, 1, false, "AdamW's decoupled weight decay (the paper: 0.01)"),
      real("clip", &PretrainSettings::clip, 0, 1e6, false, "global gradient-norm clipping (0: none)"),
      real("eta_i", &PretrainSettings::eta_i, 0, 1e6, false, "weight of the imitation MSE (the paper: 1.0)"),
      real("eta_p", &PretrainSettings::eta_p, 0, 1e6, false, "weight of the next-state prediction MSE (the paper: 0.1; --no-prediction: 0)"),
      whole("seed", &PretrainSettings::seed, 0, 1L << 62, "initialisation, sampling and mixing seed"),
      whole("rotate_every", &PretrainSettings::rotate_every, 1, 1L << 40, "batches from one pioneer before the stage's next"),
      flag("paper_order", &PretrainSettings::paper_order, "stages in the paper's body order (else as written)"),
      flag("expert_first", &PretrainSettings::expert_first, "pioneers expert, medium-expert, medium, medium-replay, random (else as written)"),
      flag("curriculum", &PretrainSettings::curriculum, "stages one body after another (--no-curriculum: false, every dataset mixed)"),
      real("validation_fraction", &PretrainSettings::validation_fraction, 0, 0.5, true, "share of each dataset's episodes held out (its last ones)"),
      whole("validation_batches", &PretrainSettings::validation_batches, 1, 1 << 20, "held-out batches per dataset and validation"),
      whole("validate_every", &PretrainSettings::validate_every, 1, 1L << 40, "batches between validations (also at every stage end)"),
      whole("checkpoint_every", &PretrainSettings::checkpoint_every, 1, 1L << 40, "batches between checkpoints (rounded up to log_every)"),
      whole("log_every", &PretrainSettings::log_every, 1, 1L << 20, "batches a progress.csv row averages"),
      whole("shards", &PretrainSettings::shards, 1, 4096,
            "micro-batches a batch is split into, each with its own sampling streams; must divide batch "
            "(under mpirun -np R: a multiple of R, default R, the ranks share them out)"),
  };
  return keys;
}

inline const PretrainKey* find_pretrain_key(std::string k) {
  for (char& c : k)
    if (c == '-') c = '_';
  for (const auto& key : pretrain_keys())
    if (key.name == k) return &key;
  return nullptr;
}

inline std::string known_pretrain_keys() {
  std::string out;
  for (const auto& k : pretrain_keys()) out += (out.empty() ? "" : ", ") + k.name;
  return out;
}

// One parsed config: its preset line, its keys in order, its stages.
struct PretrainConfigFile {
  std::string preset;
  std::vector<std::pair<const PretrainKey*, std::string>> keys;
  std::vector<PretrainStageEntry> stages;
};

inline PretrainConfigFile parse_pretrain_config(const std::string& text, const std::string& source,
                                                const std::string& base_dir) {
  PretrainConfigFile out;
  std::istringstream in(text);
  std::size_t line_no = 0;
  auto fail = [&](const std::string& why) -> void {
    throw std::invalid_argument(source + ":" + std::to_string(line_no) + ": " + why);
  };
  for (std::string raw; std::getline(in, raw);) {
    ++line_no;
    const std::string line = pretrain_detail::trim(raw.substr(0, raw.find('#')));
    if (line.empty()) continue;
    if (line.front() == '[') {
      if (line.back() != ']' || line.rfind("[stage ", 0) != 0)
        fail("'" + printable(line) + "': a section is [stage FAMILY]");
      const std::string family = pretrain_detail::trim(line.substr(7, line.size() - 8));
      if (family.empty() || family.find_first_of(" \t.") != std::string::npos)
        fail("'" + printable(line) + "': the stage needs a body family name without spaces or dots");
      out.stages.push_back({family, {pretrain::BudgetUnit::samples, 0}, {}});
      continue;
    }
    const auto eq = line.find('=');
    if (eq == std::string::npos) fail("'" + printable(line) + "' is not key = value");
    const std::string key = pretrain_detail::trim(line.substr(0, eq)), value = pretrain_detail::trim(line.substr(eq + 1));
    if (!out.stages.empty()) {
      PretrainStageEntry& st = out.stages.back();
      if (key == "budget") {
        std::istringstream v(value);
        std::string amount, unit, rest;
        v >> amount >> unit >> rest;
        if (!rest.empty() || (unit != "samples" && unit != "epochs"))
          fail("budget = '" + printable(value) + "': give N samples or N epochs");
        st.budget = {unit == "samples" ? pretrain::BudgetUnit::samples : pretrain::BudgetUnit::epochs,
                     pretrain_detail::real_in("budget", amount, 0, 1e15, true)};
      } else if (key == "dataset") {
        std::istringstream v(value);
        PretrainDatasetEntry d;
        v >> d.path >> d.level;
        for (std::string extra; v >> extra;) {
          if (extra.rfind("env=", 0) != 0) fail("dataset: '" + printable(extra) + "' (after the path and level only env=BODY)");
          d.env = extra.substr(4);
        }
        if (d.path.empty() || d.level.empty()) fail("dataset = '" + printable(value) + "': give PATH LEVEL [env=BODY]");
        if (std::filesystem::path(d.path).is_relative() && !base_dir.empty())
          d.path = (std::filesystem::path(base_dir) / d.path).lexically_normal().string();
        st.datasets.push_back(d);
      } else {
        fail("'" + printable(key) + "' in [stage " + st.family + "] (a stage has budget and dataset lines; "
             "settings go before the first stage)");
      }
      continue;
    }
    if (key == "preset") {
      out.preset = value;
      continue;
    }
    const PretrainKey* k = find_pretrain_key(key);
    if (!k) fail("unknown setting '" + printable(key) + "' (known: preset, " + known_pretrain_keys() + ")");
    out.keys.push_back({k, value});
  }
  for (const auto& st : out.stages) {
    if (st.budget.amount <= 0)
      throw std::invalid_argument(source + ": [stage " + st.family + "] has no budget line");
    if (st.datasets.empty()) throw std::invalid_argument(source + ": [stage " + st.family + "] has no dataset line");
  }
  return out;
}

// preset, then the file's keys, then the flags' (key, value) pairs.
inline PretrainSettings resolve_pretrain_settings(const PretrainConfigFile& file, const std::string& preset_flag,
                                                  const std::vector<std::pair<std::string, std::string>>& flags) {
  std::string preset = preset_flag.empty() ? (file.preset.empty() ? "default" : file.preset) : preset_flag;
  if (!preset_flag.empty() && !file.preset.empty() && preset_flag != file.preset)
    throw std::invalid_argument("--preset " + preset_flag + " contradicts 'preset = " + file.preset + "' in the config");
  PretrainSettings s = pretrain_preset(preset);
  // `model` first, so layout, prompt and timesteps given anywhere apply to the chosen sizes.
  for (const auto& [k, v] : file.keys)
    if (k->name == "model") k->read(s, v);
  for (const auto& [name, v] : flags)
    if (name == "model") find_pretrain_key(name)->read(s, v);
  for (const auto& [k, v] : file.keys)
    if (k->name != "model") k->read(s, v);
  for (const auto& [name, v] : flags) {
    const PretrainKey* k = find_pretrain_key(name);
    if (!k) throw std::invalid_argument("--" + name + ": unknown setting");
    if (k->name != "model") k->read(s, v);
  }
  s.stages = file.stages;
  if (s.stages.empty()) throw std::invalid_argument("the config has no [stage FAMILY] section");
  return s;
}

// Every setting and stage as a config file that reads back as the same run (stored in checkpoints).
inline std::string pretrain_settings_text(const PretrainSettings& s) {
  std::string t = "preset = " + s.preset + "\n";
  for (const auto& k : pretrain_keys()) t += k.name + " = " + k.write(s) + "\n";
  for (const auto& st : s.stages) {
    t += "[stage " + st.family + "]\nbudget = " + pretrain_detail::shortest(st.budget.amount) +
         (st.budget.unit == pretrain::BudgetUnit::samples ? " samples\n" : " epochs\n");
    for (const auto& d : st.datasets) t += "dataset = " + d.path + " " + d.level + (d.env.empty() ? "" : " env=" + d.env) + "\n";
  }
  return t;
}

inline std::string pretrain_help() {
  std::string h =
      "odm pretrain: pretrain one ODM model on pioneers' datasets, body after body (docs/pretraining.md)\n\n"
      "usage: odm pretrain --config FILE [--out DIR] [--resume CHECKPOINT] [--overwrite] [flags]\n"
      "  --config FILE        settings and [stage FAMILY] sections (budget, dataset lines)\n"
      "  --out DIR            run directory (default runs/pretrain)\n"
      "  --resume CKPT        continue a run bit for bit with its own settings\n"
      "  --overwrite          replace a finished or abandoned run in --out\n"
      "  --preset NAME        default or paper\n"
      "  --no-curriculum      every dataset mixed in one stage (curriculum = false)\n"
      "  --no-prompt          no morphology prompt (prompt = false)\n"
      "  --no-prediction      no next-state loss (eta_p = 0)\n"
      "  --budget-scale X     multiply every stage's budget (a quick run)\n"
      "  --threads N          kernel threads (default: ODM_NUM_THREADS or 1)\n"
      "  --KEY VALUE          any setting below\n\nsettings (config keys):\n";
  for (const auto& k : pretrain_keys()) {
    const PretrainSettings d = pretrain_preset("default"), p = pretrain_preset("paper");
    h += "  " + k.name + " (" + k.allowed + "; default " + k.write(d) + ", paper " + k.write(p) + "): " + k.help + "\n";
  }
  return h;
}

}  // namespace odm::examples
