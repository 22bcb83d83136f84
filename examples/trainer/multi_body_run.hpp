// What a run over many bodies at once (env::MultiBodyEnv) needs beside PPO, shared by
// `odm train --algo metamorph` and `odm finetune --unimal` (docs/design/0068): the body set of a
// --unimal flag, the bodies as specs of one simulator, per-body returns, every rank's episodes at
// rank 0, and each body evaluated alone in the training layout.
#pragma once

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <limits>
#include <sstream>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include "../common/bodies.hpp"
#include "odm/dist/communicator.hpp"
#include "odm/env/multi_body_env.hpp"
#include "odm/env/normalize_observation.hpp"
#include "odm/run/progress_log.hpp"

namespace odm::examples {

// The bodies of --unimal A[,B...]: a folder gives every .xml in it (or in its xml/), sorted; a
// file (or a bare Unimal name) itself. `label` names the set for the run directory.
struct UnimalSet {
  std::vector<std::string> bodies;  // "unimal:<absolute file>"
  std::string label;
};
inline UnimalSet unimal_set(const std::string& flag) {
  namespace fs = std::filesystem;
  UnimalSet set;
  std::vector<std::string> items;
  std::istringstream in(flag);
  for (std::string item; std::getline(in, item, ',');)
    if (!item.empty()) items.push_back(item);
  if (items.empty()) throw std::invalid_argument("--unimal: no body or folder given");
  std::error_code ec;
  for (const auto& item : items) {
    if (!fs::is_directory(item, ec)) {
      set.bodies.push_back(body_name("", item, "flat"));
      continue;
    }
    const fs::path dir = fs::is_directory(fs::path(item) / "xml", ec) ? fs::path(item) / "xml" : fs::path(item);
    std::vector<std::string> files;
    for (const auto& e : fs::directory_iterator(dir))
      if (e.path().extension() == ".xml") files.push_back(fs::absolute(e.path()).lexically_normal().string());
    std::sort(files.begin(), files.end());
    if (files.empty()) throw std::invalid_argument("--unimal " + printable(item) + ": no .xml files in " + dir.string());
    for (const auto& f : files) set.bodies.push_back(kUnimalPrefix + f);
    if (items.size() == 1) set.label = "unimal-set-" + fs::absolute(dir).lexically_normal().parent_path().filename().string();
  }
  for (std::size_t i = 0; i < set.bodies.size(); ++i)
    for (std::size_t j = i + 1; j < set.bodies.size(); ++j)
      if (set.bodies[i] == set.bodies[j])
        throw std::invalid_argument("--unimal: body '" + body_label(set.bodies[i]) + "' is given twice");
  if (set.label.empty()) set.label = "unimal-set-" + std::to_string(set.bodies.size());
  return set;
}

// The bodies as specs of one environment type (a set must not mix kinds).
template <class E>
std::vector<typename env::MultiBodyEnv<E>::BodySpec> specs_of(const std::vector<std::string>& names) {
  std::vector<typename env::MultiBodyEnv<E>::BodySpec> specs;
  for (const auto& n : names)
    with_body(n, [&]<class F>(const Body<F>& b) {
      if constexpr (std::is_same_v<E, F>) {
        specs.push_back({b.name, b.make});
        return 0;
      } else {
        throw std::invalid_argument("body '" + printable(n) + "' is of another kind than '" + names.front() +
                                    "'; a set trains bodies of one simulator");
        return 0;
      }
    });
  return specs;
}

// episodes.csv of a many-body run: every finished episode with its copy and body.
struct BodyEpisodeRow {
  long iteration, timesteps, copy, body;
  double episode_return;
  long length;
};
// (evaluations.csv: index_name "episode", the episode's number in its body's evaluation)
inline std::vector<run::Column<BodyEpisodeRow>> body_episode_columns(const char* index_name = "copy") {
  return {{"iteration", [](const BodyEpisodeRow& r) { return double(r.iteration); }, run::integer},
          {"total_timesteps", [](const BodyEpisodeRow& r) { return double(r.timesteps); }, run::integer},
          {index_name, [](const BodyEpisodeRow& r) { return double(r.copy); }, run::integer},
          {"body", [](const BodyEpisodeRow& r) { return double(r.body); }, run::integer},
          {"return", [](const BodyEpisodeRow& r) { return r.episode_return; }},
          {"length", [](const BodyEpisodeRow& r) { return double(r.length); }, run::integer}};
}

// bodies.csv: index and name.
inline std::string bodies_csv(const std::vector<std::string>& names) {
  std::string t = "body,name\n";
  for (std::size_t b = 0; b < names.size(); ++b) t += std::to_string(b) + "," + body_label(names[b]) + "\n";
  return t;
}

// Each body's last `recent` returns; their mean, averaged over the bodies that have any.
struct PerBodyReturns {
  explicit PerBodyReturns(Index bodies, std::size_t recent_episodes = 10)
      : recent(std::size_t(bodies)), keep(recent_episodes) {}
  void add(Index body, double r) {
    auto& v = recent[std::size_t(body)];
    if (v.size() == keep) v.erase(v.begin());
    v.push_back(r);
  }
  std::pair<double, long> mean() const {
    double sum = 0;
    long seen = 0;
    for (const auto& v : recent)
      if (!v.empty()) {
        double s = 0;
        for (double x : v) s += x;
        sum += s / double(v.size()), ++seen;
      }
    return {seen > 0 ? sum / double(seen) : std::numeric_limits<double>::quiet_NaN(), seen};
  }
  // Exactly, for a checkpoint (episodes.csv holds the returns rounded): a line per body.
  std::string text() const {
    std::string t;
    char v[40];
    for (const auto& r : recent) {
      for (std::size_t i = 0; i < r.size(); ++i) std::snprintf(v, sizeof v, "%s%a", i ? " " : "", r[i]), t += v;
      t += "\n";
    }
    return t;
  }
  void read(const std::string& text, const std::string& source) {
    std::istringstream in(text);
    std::size_t b = 0;
    for (std::string line; std::getline(in, line); ++b) {
      if (b >= recent.size()) throw IoError(source + ": per-body returns for more than " + std::to_string(recent.size()) + " bodies");
      recent[b].clear();
      std::istringstream l(line);
      for (std::string x; l >> x;) recent[b].push_back(std::strtod(x.c_str(), nullptr));
    }
  }
  std::vector<std::vector<double>> recent;
  std::size_t keep;
};

// Every rank's finished episodes at rank 0, in the order one process holding every copy takes
// them (copy by copy: rank 0's copies, then rank 1's, ...), with global copy indices; elsewhere
// `episodes` ends empty. Once per iteration, a few rows per rank: text through gather().
inline void gather_body_episodes(dist::Communicator& comm, std::vector<env::BodyEpisode>& episodes, Index first_copy,
                                 std::string& text) {
  text.clear();
  for (const auto& e : episodes) {
    char line[96];
    std::snprintf(line, sizeof line, "%ld %ld %ld %a\n", long(first_copy + e.copy), long(e.body), long(e.length),
                  e.episode_return);
    text += line;
  }
  const std::vector<std::string> all = comm.gather(text);
  episodes.clear();
  for (const auto& t : all) {
    std::istringstream in(t);
    for (std::string line; std::getline(in, line);) {
      env::BodyEpisode e;
      long copy = 0, body = 0, length = 0;
      char value[64] = {};
      if (std::sscanf(line.c_str(), "%ld %ld %ld %63s", &copy, &body, &length, value) != 4)
        throw IoError("a rank's episode row '" + printable(line, 60) + "' is unreadable");
      e.copy = Index(copy), e.body = Index(body), e.length = Index(length);
      e.episode_return = std::strtod(value, nullptr);
      episodes.push_back(e);
    }
  }
}

// One body alone in the training layout (K, m and exteroception as trained), its observations
// normalised with the training run's statistics, frozen: what a per-body evaluation plays.
// stats(columns) gives the statistics of the normalised columns; f(norm) gets the normalised
// environment (its inner MultiBodyEnv holds the one body).
struct TrainingLayout {
  Index tokens = 0, slots = 0;
  bool exteroception = true;
};
template <class E, class Stats, class F>
void with_body_alone(const typename env::MultiBodyEnv<E>::BodySpec& spec, const TrainingLayout& layout,
                     Stats&& stats, double clip, Index copies, F&& f) {
  env::MultiBodyEnv<E> venv({spec}, copies, 2, layout.tokens, layout.exteroception, layout.slots);
  env::NormalizeObservation<env::MultiBodyEnv<E>> norm(venv, clip, 1e-8, venv.layout().proprioception());
  norm.load_state(stats(venv.layout().proprioception()));
  norm.set_training(false);
  f(norm);
}

}  // namespace odm::examples
