// A run's checkpoint beyond its tensors: the metadata a trainer writes (what ran, with what
// settings, how far it got, the normalisers' statistics, the run state for an exact resume), and
// a checked reader for it.
//
//   io::Metadata meta = {{"odm.body", "hopper"}, {"odm.iteration", "12"}, ...};
//   meta.merge(run::normaliser_entries("odm.obs_norm", obs.state()));
//   meta.emplace("odm.run_state", run::save_run_state(ppo, venv));       // "" if not snapshottable
//   io::save_checkpoint<float>(path, policy, optimizer, meta);          // atomic
//
//   auto m = run::RunMetadata::read(path);        // header only, validated
//   m.text("odm.body"); m.integer("odm.iteration", 0, kMaxCount);
//   obs.load_state(m.normaliser("odm.obs_norm", obs_size));
//   bool exact = run::restore_run_state(m, ppo, venv);   // false: no run state (older file)
//
// Every accessor names the file, the key, the value (escaped) and what was expected, so a damaged
// or hostile checkpoint is refused with a sentence, never with "stol" or a range-check text.
#pragma once

#include <charconv>
#include <cstdint>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "odm/core/error.hpp"
#include "odm/env/running_mean_std.hpp"
#include "odm/env/snapshot.hpp"
#include "odm/io/checkpoint.hpp"
#include "odm/io/state_stream.hpp"

namespace odm::run {

using io::CheckpointError;

inline constexpr long kMaxCount = long(1) << 53;  // counters beyond this are not a real run's

// A trainer whose own state (counters, RNGs, recent episodes) goes into the run state.
template <class T>
concept RunStateful = requires(const T& ct, T& t, io::StateWriter& w, io::StateReader& r) {
  ct.save_state(w);
  t.load_state(r, true);
};

class RunMetadata {
 public:
  RunMetadata(io::Metadata entries, std::string source)
      : entries_(std::move(entries)), source_(std::move(source)) {}

  // Reads and validates the file (io::SafetensorsFile), keeping its metadata.
  static RunMetadata read(const std::string& path) {
    const auto file = io::SafetensorsFile::read(path);
    return RunMetadata(io::Metadata(file.metadata().begin(), file.metadata().end()), path);
  }

  const std::string& source() const { return source_; }
  const io::Metadata& entries() const { return entries_; }
  bool has(const std::string& key) const { return entries_.count(key) != 0; }

  const std::string& text(const std::string& key) const {
    const auto it = entries_.find(key);
    if (it == entries_.end())
      throw CheckpointError(source_ + ": not an odm run checkpoint (no '" + key + "')");
    return it->second;
  }

  // A whole number in [lo, hi].
  long integer(const std::string& key, long lo, long hi) const {
    const std::string& v = text(key);
    long x = 0;
    const auto r = std::from_chars(v.data(), v.data() + v.size(), x);
    if (v.empty() || r.ec != std::errc() || r.ptr != v.data() + v.size() || x < lo || x > hi)
      throw CheckpointError(source_ + ": metadata '" + key + "' is '" + printable(v) +
                            "', not a whole number in [" + std::to_string(lo) + ", " +
                            std::to_string(hi) + "]");
    return x;
  }

  // A standard engine's state as its text form (the legacy 'odm.rng' key).
  void engine(const std::string& key, std::mt19937_64& out) const {
    std::istringstream in(text(key));
    std::mt19937_64 e;
    in >> e;
    std::string rest;
    if (in.fail() || (in >> rest, !rest.empty()))
      throw CheckpointError(source_ + ": metadata '" + key + "' is not an mt19937_64 state ('" +
                            printable(text(key), 40) + "')");
    out = e;
  }

  // The statistics normaliser_entries() wrote under prefix, for `size` entries.
  env::RunningMeanStd::State normaliser(const std::string& prefix, Index size) const {
    env::RunningMeanStd::State s;
    const auto mean = numbers(prefix + ".mean", std::size_t(size));
    const auto var = numbers(prefix + ".var", std::size_t(size));
    const auto count = numbers(prefix + ".count", 1);
    s.mean = Eigen::Map<const Eigen::VectorXd>(mean.data(), size);
    s.var = Eigen::Map<const Eigen::VectorXd>(var.data(), size);
    s.count = count[0];
    if (!s.mean.allFinite() || !s.var.allFinite() || (s.var.array() < 0).any() ||
        !std::isfinite(s.count) || s.count < 0)
      throw CheckpointError(source_ + ": metadata '" + prefix +
                            ".*': mean and var must be finite, var and count non-negative");
    return s;
  }

 private:
  std::vector<double> numbers(const std::string& key, std::size_t expected) const {
    text(key);  // named if missing
    std::vector<double> v;
    try {
      v = io::decode_numbers(entries_, key);
    } catch (const CheckpointError& e) {
      throw CheckpointError(source_ + ": " + e.what());
    }
    if (v.size() != expected)
      throw CheckpointError(source_ + ": metadata '" + key + "' holds " + std::to_string(v.size()) +
                            " numbers, expected " + std::to_string(expected));
    return v;
  }

  io::Metadata entries_;
  std::string source_;
};

// A normaliser's statistics as metadata: <prefix>.mean, .var and .count.
inline io::Metadata normaliser_entries(const std::string& prefix, const env::RunningMeanStd::State& s) {
  auto vec = [](const Eigen::VectorXd& v) { return std::vector<double>(v.data(), v.data() + v.size()); };
  return {{prefix + ".mean", io::encode_numbers(vec(s.mean))},
          {prefix + ".var", io::encode_numbers(vec(s.var))},
          {prefix + ".count", io::encode_numbers({s.count})}};
}

inline constexpr const char* kRunStateKey = "odm.run_state";
// Rank r's run state in a data-parallel run's checkpoint (rank 0's is kRunStateKey).
inline std::string run_state_key(int rank) {
  return rank == 0 ? std::string(kRunStateKey) : std::string(kRunStateKey) + ".rank" + std::to_string(rank);
}

// The run state for an exact resume: the trainer's own state, then every environment copy's
// (docs/design/0038). Empty where the vector environment cannot be snapshot.
template <RunStateful Trainer, class Venv>
std::string save_run_state(const Trainer& trainer, const Venv& venv) {
  if constexpr (env::SnapshottableVector<Venv>) {
    io::StateWriter w;
    trainer.save_state(w);
    venv.save_snapshot(w);
    return w.text();
  } else {
    return {};
  }
}

// Restores what save_run_state() wrote; false when there is none to restore (an older checkpoint,
// or an environment without snapshots), and the caller resumes approximately.
// `key`: where the state is (a data-parallel run keeps rank r's under run_state_key(r)).
template <RunStateful Trainer, class Venv>
bool restore_run_state(const RunMetadata& m, Trainer& trainer, Venv& venv,
                       const std::string& key = kRunStateKey) {
  if constexpr (env::SnapshottableVector<Venv>) {
    if (!m.has(key)) return false;
    auto r = io::StateReader::from_text(m.text(key), m.source() + ": " + key);
    trainer.load_state(r, /*environment_restored=*/true);
    venv.load_snapshot(r);
    r.finish();
    return true;
  } else {
    return false;
  }
}

}  // namespace odm::run
