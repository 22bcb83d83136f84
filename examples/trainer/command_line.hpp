// `odm train`'s command line, read through the settings table (examples/common/settings.hpp):
// "--name value", "--name=value", a switch alone ("--keep-checkpoints") or with true/false/1/0,
// '-' or '_' in names, our names or SB3's aliases. --help, --list-settings and docs/trainer.md are
// printed from the same table.
#pragma once

#include <cstdio>
#include <filesystem>
#include <map>
#include <stdexcept>
#include <string>
#include <vector>

#include "../common/settings.hpp"

namespace odm::examples {

struct TrainCommandLine {
  std::map<std::string, std::string> flags;  // flag-only settings given, by name
  SettingsLayer settings{"flag", {}, {}};    // the rest, applied over every file
  bool help = false;

  bool given(const std::string& name) const {
    if (flags.count(name)) return true;
    for (const auto& e : settings.entries)
      if (e.setting->name == name) return true;
    return false;
  }
  std::string flag(const std::string& name, const std::string& fallback) const {
    const auto it = flags.find(name);
    return it == flags.end() ? fallback : it->second;
  }
  bool flag_switch(const std::string& name, bool fallback) const {
    const auto it = flags.find(name);
    if (it == flags.end()) return fallback;
    try {
      return detail::to_switch(it->second);
    } catch (const std::invalid_argument& e) {
      throw std::invalid_argument("--" + name + ": " + e.what());
    }
  }
};

inline bool is_switch_value(const std::string& v) {
  return v == "true" || v == "false" || v == "1" || v == "0";
}

// collect: the command is odm collect, which also takes the "collect" group's flags.
inline TrainCommandLine parse_train_command_line(int argc, char** argv, bool collect = false) {
  TrainCommandLine cl;
  std::map<std::string, std::string> seen;  // name -> as written
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "-h") {
      cl.help = true;
      continue;
    }
    if (a.rfind("--", 0) != 0 || a.size() == 2)
      throw std::invalid_argument("expected --flag value, got '" + printable(a) + "'");
    std::string written = a.substr(2), value;
    bool has_value = false;
    if (const auto eq = written.find('='); eq != std::string::npos) {
      value = written.substr(eq + 1);
      written.resize(eq);
      has_value = true;
    }
    const Setting* s = find_setting(written);
    if (!s)
      throw std::invalid_argument("unknown flag --" + printable(written) + " (see --help; known: " +
                                  known_settings(true) + ")");
    if (!has_value) {
      if (s->type == "switch") {
        if (i + 1 < argc && is_switch_value(argv[i + 1])) value = argv[++i];
        else value = "true";
      } else {
        if (i + 1 >= argc || std::string(argv[i + 1]).rfind("--", 0) == 0)
          throw std::invalid_argument("--" + printable(written) + ": needs a value (" + s->type + ", " +
                                      s->allowed + ")");
        value = argv[++i];
      }
    }
    if (const auto [at, fresh] = seen.emplace(s->name, written); !fresh)
      throw std::invalid_argument(at->second == written
                                      ? "--" + printable(written) + " is given twice"
                                      : "--" + printable(written) + " and --" + at->second +
                                            " are the same setting, given twice");
    if (s->name == "help") {
      cl.help = true;
      continue;
    }
    if (s->group == "collect" && !collect)
      throw std::invalid_argument("--" + printable(written) + " is a setting of odm collect, not of this command");
    if (s->scope == Scope::flag_only) {
      if (s->type == "switch" && !is_switch_value(value))
        throw std::invalid_argument("--" + printable(written) + ": '" + printable(value) + "' is not true or false");
      if (s->type == "integer") {
        try {
          detail::to_whole(value, 0, 1e12);
        } catch (const std::invalid_argument& e) {
          throw std::invalid_argument("--" + s->name + ": " + e.what());
        }
      }
      cl.flags[s->name] = value;
      continue;
    }
    try {
      TrainSettings probe;
      s->read(probe, value);
    } catch (const std::invalid_argument& e) {  // ValueError too
      throw std::invalid_argument("--" + printable(written) + ": " + e.what());
    }
    cl.settings.entries.push_back({s, written, value, 0});
  }
  return cl;
}

namespace detail {
inline std::string default_text(const Setting& s) {
  if (!s.write) return s.fixed_default;
  return s.write(TrainSettings{});
}
inline std::string flag_name(const std::string& name) {
  std::string f = name;
  for (char& c : f)
    if (c == '_') c = '-';
  return "--" + f;
}
inline const std::vector<std::string>& groups() {
  static const std::vector<std::string> g = {"command line", "run", "evaluation", "ppo", "policy", "collect"};
  return g;
}
}  // namespace detail

// `odm train --help`.
inline std::string train_help(const std::string& bodies) {
  std::string out =
      "odm train: train a policy with PPO on a body\n\n"
      "usage: odm train [--flag value | --flag=value | --switch] ...\n"
      "Values come from, lowest first: the defaults (preset sb3: SB3's PPO defaults), the body's\n"
      "settings file (tuned settings shipped per body, as rl-baselines3-zoo's), --config, flags.\n"
      "Every setting is also a settings-file key (key = value); SB3's names are accepted too.\n"
      "odm train --body hopper --list-settings shows each value in effect and where it came from.\n\n"
      "bodies: " + bodies + "\n";
  for (const auto& g : detail::groups()) {
    out += "\n" + g + (g == "collect" ? " (odm collect only: the pioneer's datasets)" : "") + ":\n";
    for (const auto& s : settings_table()) {
      if (s.group != g) continue;
      std::string head = "  " + detail::flag_name(s.name);
      if (s.type != "switch") head += " <" + s.type + ">";
      head.resize(std::max<std::size_t>(head.size() + 1, 34), ' ');
      out += head + s.help + "\n";
      std::string more;
      const std::string d = detail::default_text(s);
      if (!d.empty()) more += "default " + d;
      if (!s.allowed.empty()) more += (more.empty() ? "" : "; ") + std::string("allowed ") + s.allowed;
      if (!s.aliases.empty()) {
        more += (more.empty() ? "" : "; ") + std::string("also ");
        for (std::size_t k = 0; k < s.aliases.size(); ++k) more += (k ? ", " : "") + s.aliases[k];
      }
      if (!more.empty()) out += std::string(34, ' ') + "(" + more + ")\n";
    }
  }
  return out;
}

// docs/trainer.md: the same table as Markdown (a test checks the file is up to date).
inline std::string train_reference_markdown() {
  std::string out =
      "# `odm train` settings\n\n"
      "Generated by `odm train --help-markdown` from the settings table in\n"
      "`examples/common/settings.hpp`; a test (`example.odm_trainer_doc_is_current`) fails when this\n"
      "file and the table disagree. Regenerate with\n"
      "`build/release/examples/odm train --help-markdown > docs/trainer.md`.\n\n"
      "Values come from, lowest first: the defaults (preset `sb3`, SB3's PPO defaults), the body's\n"
      "settings file (`examples/trainer/settings/<body>.cfg`, tuned settings shipped per body as\n"
      "rl-baselines3-zoo's hyperparameter files; `--body-settings false` leaves it out; it is applied\n"
      "over preset `sb3` only), `--config <file>`, then flags. A run prints every value with its source\n"
      "and stores the same lines in `<out>/settings.txt`, which reads back as a `--config` file.\n\n"
      "Every setting except the command-line group is also a settings-file key (`key = value`, `#`\n"
      "comments). Flags are `--name value`, `--name=value`, or a switch alone (`--keep-checkpoints`);\n"
      "`-` and `_` are the same in names; the aliases are SB3's and rl-baselines3-zoo's names.\n";
  for (const auto& g : detail::groups()) {
    out += "\n## " + g + (g == "collect" ? " (`odm collect` only: the pioneer's datasets, docs/datasets.md)" : "") +
           "\n\n| setting | type | default | allowed | aliases | meaning |\n|---|---|---|---|---|---|\n";
    for (const auto& s : settings_table()) {
      if (s.group != g) continue;
      std::string aliases;
      for (const auto& a : s.aliases) aliases += (aliases.empty() ? "" : ", ") + std::string("`") + a + "`";
      std::string allowed = s.allowed;
      for (std::size_t p = 0; (p = allowed.find('|', p)) != std::string::npos; p += 2) allowed.replace(p, 1, "\\|");
      out += "| `" + detail::flag_name(s.name) + "` | " + s.type + " | " +
             (detail::default_text(s).empty() ? "" : "`" + detail::default_text(s) + "`") + " | " + allowed +
             " | " + aliases + " | " + s.help + " |\n";
    }
  }
  return out;
}

}  // namespace odm::examples
