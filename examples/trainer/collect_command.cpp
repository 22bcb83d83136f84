// odm collect and odm dataset (collect_command.hpp): a pioneer per body and D4RL's five levels.
//
// A collection folder (--out, default runs/pioneers/<body>) holds
//   collect.txt             what the collection is (body, sizes, the pioneer's settings): a
//                           --resume must match it
//   pioneer/                the pioneer's run: checkpoint.safetensors (exact resume, design 0038),
//                           snapshot-<step>.safetensors (policy + observation statistics),
//                           rollout-<iteration>.bin (each rollout it saw, raw), trained.txt (done)
//   snapshots.csv           each snapshot's stochastic evaluation (the medium level's choice)
//   progress.csv            SB3's columns per pioneer iteration (as odm train's), then one row per
//                           phase: the snapshots' evaluation and each level (collect/* columns)
//   random.hdf5, medium.hdf5, medium-replay.hdf5, expert.hdf5, medium-expert.hdf5   D4RL layout
//   minari/<level>/data/main_data.hdf5   with --minari
//   summary.txt             the levels' statistics and this process's wall times
// Every file is written whole or not at all (a temporary renamed into place), and every stage
// skips what an earlier process finished, so a collection killed anywhere (kill -9 included)
// continues with --resume and ends with the files an uninterrupted one writes (design 0057).
#include "collect_command.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include "../common/bodies.hpp"
#include "../common/cli.hpp"
#include "../common/settings.hpp"
#include "body_settings.hpp"
#include "command_line.hpp"
#include "odm/data/d4rl_file.hpp"
#include "odm/data/minari_file.hpp"
#include "odm/env/physics_state.hpp"
#include "odm/io/checkpoint.hpp"
#include "odm/io/durable_file.hpp"
#include "odm/io/progress.hpp"
#include "odm/rl/evaluate.hpp"
#include "odm/rl/gaussian_actor.hpp"
#include "odm/rl/mlp_actor_critic.hpp"
#include "odm/rl/ppo.hpp"
#include "odm/rl/ppo_columns.hpp"
#include "odm/run/progress_log.hpp"
#include "odm/run/run_checkpoint.hpp"
#include "odm/run/run_directory.hpp"
#include "odm/run/stop_signal.hpp"
#include "rollout_recorder.hpp"

namespace odm::examples {
namespace {

namespace fs = std::filesystem;
using CollectPolicy = rl::MlpActorCritic<float>;  // the policy odm train trains
using Clock = std::chrono::steady_clock;

// Seeds of the acting, apart from training's and from each other.
constexpr std::uint64_t kRandomSeed = 101, kMediumSeed = 202, kExpertSeed = 303, kEvalSeed = 404;

struct Stopped {  // a stop signal arrived where nothing half-done may be kept
  int signal;
};

// --debug-kill-at: the process ends at once (no destructors, no flush of HDF5) at the n-th point.
long g_kill_at = 0, g_kill_count = 0;
void kill_point(const std::string& where) {
  if (g_kill_at > 0 && ++g_kill_count == g_kill_at) {
    std::fprintf(stderr, "odm collect: --debug-kill-at %ld: ending at once (%s)\n", g_kill_at, where.c_str());
    std::fflush(stderr);
    std::_Exit(137);  // what a shell reports for kill -9
  }
}

struct Plan {
  std::string body, out, label;
  bool resume = false, overwrite = false, minari = false;
  long level_steps = 0, snapshot_every = 0, snapshot_episodes = 0;
  Settings settings;
  std::string identity;  // collect.txt
};

long whole_flag(const TrainCommandLine& cl, const std::string& name, long fallback, double lo, double hi) {
  if (!cl.flags.count(name)) return fallback;
  try {
    return detail::to_whole(cl.flags.at(name), lo, hi);
  } catch (const std::invalid_argument& e) {
    std::string flag = name;
    std::replace(flag.begin(), flag.end(), '_', '-');
    throw std::invalid_argument("--" + flag + ": " + e.what());
  }
}

std::string padded(long v, int width) {
  std::string s = std::to_string(v);
  return std::string(std::size_t(std::max<int>(0, width - int(s.size()))), '0') + s;
}
std::string snapshot_name(long step) { return "snapshot-" + padded(step, 12) + ".safetensors"; }
std::string rollout_name(long iteration) { return "rollout-" + padded(iteration, 8) + ".bin"; }
// The number in "<prefix><digits><suffix>", or -1.
long numbered(const std::string& name, const std::string& prefix, const std::string& suffix) {
  if (!name.starts_with(prefix) || !name.ends_with(suffix) || name.size() <= prefix.size() + suffix.size()) return -1;
  const std::string digits = name.substr(prefix.size(), name.size() - prefix.size() - suffix.size());
  if (digits.find_first_not_of("0123456789") != std::string::npos) return -1;
  return std::stol(digits);
}
std::vector<std::pair<long, std::string>> numbered_files(const std::string& dir, const std::string& prefix,
                                                         const std::string& suffix) {
  std::vector<std::pair<long, std::string>> out;
  for (const auto& e : fs::directory_iterator(dir))
    if (const long n = numbered(e.path().filename().string(), prefix, suffix); n >= 0)
      out.emplace_back(n, e.path().string());
  std::sort(out.begin(), out.end());
  return out;
}

std::string read_text(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

// ---- the raw rollouts (medium-replay's rows), one file per iteration ----

// Version 2 holds the physics states (nq, nv columns; 0 for a body without them).
constexpr char kRolloutMagic[8] = {'o', 'd', 'm', 'r', 'o', 'l', 'l', '2'};
constexpr std::size_t kRolloutHead = 8 + 6 * 8;

template <class Rollout>
void write_rollout(const std::string& path, const Rollout& r) {
  const std::int64_t head[6] = {r.copies, r.steps, r.observations.cols(), r.actions.cols(), r.qpos.cols(),
                                r.qvel.cols()};
  auto bytes = [](const auto* p, std::size_t n) { return std::string_view(reinterpret_cast<const char*>(p), n); };
  const std::string_view pieces[] = {
      bytes(kRolloutMagic, 8), bytes(head, sizeof head),
      bytes(r.observations.data(), std::size_t(r.observations.size()) * 4),
      bytes(r.actions.data(), std::size_t(r.actions.size()) * 4),
      bytes(r.next_observations.data(), std::size_t(r.next_observations.size()) * 4),
      bytes(r.qpos.data(), std::size_t(r.qpos.size()) * 4), bytes(r.qvel.data(), std::size_t(r.qvel.size()) * 4),
      bytes(r.rewards.data(), r.rewards.size() * 4), bytes(r.terminals.data(), r.terminals.size()),
      bytes(r.timeouts.data(), r.timeouts.size())};
  io::write_file_atomically(path, pieces);
}

// Appends rollout file `path`'s rows of copy c to d at row `at` (copy-major: each copy's steps in
// order, so an episode's rows stay together).
void read_rollout_into(const std::string& path, Index copies, Index steps, data::Dataset& d,
                       std::vector<Index>& at) {
  const std::string s = read_text(path);
  const Index ns = d.observations.cols(), na = d.actions.cols(), rows = copies * steps;
  const Index nq = d.qpos.cols(), nv = d.qvel.cols();
  const std::size_t want = kRolloutHead + std::size_t(rows) * std::size_t(4 * (2 * ns + na + nq + nv + 1) + 2);
  std::int64_t head[6] = {};
  if (s.size() >= kRolloutHead) std::memcpy(head, s.data() + 8, sizeof head);
  if (s.size() != want || std::memcmp(s.data(), kRolloutMagic, 8) != 0 || head[0] != copies ||
      head[1] != steps || head[2] != ns || head[3] != na || head[4] != nq || head[5] != nv)
    throw ValueError(path + ": not a rollout of " + std::to_string(copies) + " copies x " +
                     std::to_string(steps) + " steps for this body (" + std::to_string(s.size()) +
                     " bytes, expected " + std::to_string(want) + "); remove the collection and start again");
  const char* p = s.data() + kRolloutHead;
  auto block = [&](std::size_t width_bytes) {
    const char* b = p;
    p += std::size_t(rows) * width_bytes;
    return b;
  };
  const char* obs = block(std::size_t(ns) * 4);
  const char* act = block(std::size_t(na) * 4);
  const char* next = block(std::size_t(ns) * 4);
  const char* qpos = block(std::size_t(nq) * 4);
  const char* qvel = block(std::size_t(nv) * 4);
  const char* rew = block(4);
  const char* term = block(1);
  const char* trunc = block(1);
  for (Index c = 0; c < copies; ++c)
    for (Index t = 0; t < steps; ++t) {
      const std::size_t src = std::size_t(c * steps + t), dst = std::size_t(at[std::size_t(c)]++);
      std::memcpy(d.observations.row(Index(dst)).data(), obs + src * std::size_t(ns) * 4, std::size_t(ns) * 4);
      std::memcpy(d.actions.row(Index(dst)).data(), act + src * std::size_t(na) * 4, std::size_t(na) * 4);
      std::memcpy(d.next_observations.row(Index(dst)).data(), next + src * std::size_t(ns) * 4, std::size_t(ns) * 4);
      if (nq > 0) std::memcpy(d.qpos.row(Index(dst)).data(), qpos + src * std::size_t(nq) * 4, std::size_t(nq) * 4);
      if (nv > 0) std::memcpy(d.qvel.row(Index(dst)).data(), qvel + src * std::size_t(nv) * 4, std::size_t(nv) * 4);
      std::memcpy(&d.rewards[Index(dst)], rew + src * 4, 4);
      d.terminals[dst] = std::uint8_t(term[src]);
      d.timeouts[dst] = std::uint8_t(trunc[src]);
    }
}

// Each copy's stream ends where the collection stopped: a time-out there unless it ended anyway
// (D4RL marks the end of collection so), so episodes of different copies never join.
void end_streams(data::Dataset& d, const std::vector<Index>& ends) {
  for (Index e : ends)
    if (e > 0 && !d.episode_ends_at(e - 1)) d.timeouts[std::size_t(e - 1)] = 1;
}

// Rows of zeros; physics states of the given widths (none when both are 0).
data::Dataset empty_dataset(const env::Morphology& body, Index rows, env::PhysicsSize ps) {
  data::Dataset d;
  if (ps.positions > 0) d.qpos.setZero(rows, ps.positions);
  if (ps.velocities > 0) d.qvel.setZero(rows, ps.velocities);
  d.body = body;
  d.observations.setZero(rows, body.flat_obs_size());
  d.next_observations.setZero(rows, body.flat_obs_size());
  d.actions.setZero(rows, body.flat_action_size());
  d.rewards.setZero(rows);
  d.terminals.assign(std::size_t(rows), 0);
  d.timeouts.assign(std::size_t(rows), 0);
  return d;
}

// ---- progress.csv ----

// A row of progress.csv: a pioneer iteration (phase 0: SB3's columns, as odm train writes them), or
// a phase after training (its own columns; the iteration column then counts on from the last
// iteration, so the first column keys every row and a resume keeps exactly the finished ones).
constexpr long kPhaseEvaluation = 1, kPhaseFirstLevel = 2;  // levels in kLevelNames' order
constexpr const char* kLevelNames[] = {"random", "medium", "medium-replay", "expert", "medium-expert"};
struct CollectRow {
  rl::IterationStats ppo;
  long phase = 0;
  double steps = std::nan(""), seconds = std::nan(""), return_mean = std::nan("");
};
std::vector<run::Column<CollectRow>> collect_columns() {
  std::vector<run::Column<CollectRow>> columns;
  for (const auto& c : rl::ppo_columns()) {
    const bool key = columns.empty();
    columns.push_back({c.name, [f = c.value, key](const CollectRow& r) { return r.phase == 0 || key ? f(r.ppo) : std::nan(""); },
                       c.kind});
  }
  const auto phase_only = [](double CollectRow::*m) {
    return [m](const CollectRow& r) { return r.phase == 0 ? std::nan("") : r.*m; };
  };
  columns.push_back({"collect/phase", [](const CollectRow& r) { return double(r.phase); }, run::integer});
  columns.push_back({"collect/phase_steps", phase_only(&CollectRow::steps), run::integer});
  columns.push_back({"collect/phase_seconds", phase_only(&CollectRow::seconds)});
  columns.push_back({"collect/phase_steps_per_s",
                     [](const CollectRow& r) { return r.phase == 0 ? std::nan("") : r.steps / r.seconds; }});
  columns.push_back({"collect/phase_return_mean", phase_only(&CollectRow::return_mean)});
  return columns;
}

// ---- snapshots: a policy and the observation statistics it acts with ----

struct Evaluated {
  long step = 0;
  double return_mean = 0, return_std = 0, length_mean = 0;
};

std::string evaluations_text(const std::vector<Evaluated>& v) {
  std::string s = "step,return_mean,return_std,length_mean\n";
  char line[160];
  for (const auto& e : v) {
    std::snprintf(line, sizeof line, "%ld,%.17g,%.17g,%.17g\n", e.step, e.return_mean, e.return_std, e.length_mean);
    s += line;
  }
  return s;
}
std::vector<Evaluated> read_evaluations(const std::string& path) {
  std::istringstream in(read_text(path));
  std::string line;
  std::getline(in, line);
  std::vector<Evaluated> v;
  while (std::getline(in, line)) {
    Evaluated e;
    if (std::sscanf(line.c_str(), "%ld,%lf,%lf,%lf", &e.step, &e.return_mean, &e.return_std, &e.length_mean) != 4)
      throw ValueError(path + ": cannot read the line '" + printable(line) + "'; remove the file to evaluate again");
    v.push_back(e);
  }
  return v;
}

std::string mean_std(double m, double s) {
  char b[80];
  std::snprintf(b, sizeof b, "%.2f +- %.2f", m, s);
  return b;
}

// ---- the collection of one body ----

template <class E>
class Collection {
 public:
  Collection(const Body<E>& body, const Plan& plan)
      : b_(body), p_(plan), s_(plan.settings.values()), config_(s_.ppo),
        raw_(body.make, s_.envs, int(s_.threads)), recorder_(raw_, config_.steps_per_env),
        obs_(recorder_, config_.normalization_clip), reward_(obs_, config_.gamma, config_.normalization_clip),
        policy_(raw_.morphology(), s_.policy), dir_(plan.out) {}

  int run() {
    for (const auto& f : dir_.removed_temporaries()) std::printf("removed a stale %s\n", f.c_str());
    prepare_folder();
    pioneer_dir_.emplace(dir_.file("pioneer"));  // after --overwrite has cleared the folder
    log_.emplace(dir_.file("progress.csv"), collect_columns());
    std::printf("odm collect: body %s -> %s\n%s", p_.body.c_str(), p_.out.c_str(), p_.settings.provenance_text().c_str());
    const auto t0 = Clock::now();
    const long final_step = train();
    const double train_seconds = seconds_since(t0);
    const long per = s_.envs * long(config_.steps_per_env);
    final_iteration_ = final_step / per;
    if (!log_open_) {  // trained by an earlier process: keep its rows and the finished phases'
      long done = 0;
      if (fs::exists(dir_.file("snapshots.csv")))
        for (done = 1; done <= long(std::size(kLevelNames)) &&
                       fs::exists(dir_.file(std::string(kLevelNames[done - 1]) + ".hdf5"));)
          ++done;
      log_->resume(double(final_iteration_ + done));
      log_open_ = true;
    }
    const auto t1 = Clock::now();
    const std::vector<Evaluated> evals = evaluate_snapshots();
    const double eval_seconds = seconds_since(t1);
    // The expert is the final policy; medium the snapshot nearest a third of its return.
    const Evaluated expert = evals.back();
    const double target = expert.return_mean / 3;
    std::optional<Evaluated> medium;
    for (const auto& e : evals)
      if (e.step > 0 && e.step < final_step &&
          (!medium || std::abs(e.return_mean - target) < std::abs(medium->return_mean - target)))
        medium = e;
    if (!medium) throw ValueError("the pioneer kept no snapshot between its untrained and final policies");
    std::printf("expert: step %ld, return %s; medium: snapshot at step %ld, return %s (target %.2f)\n",
                expert.step, mean_std(expert.return_mean, expert.return_std).c_str(), medium->step,
                mean_std(medium->return_mean, medium->return_std).c_str(), target);

    const auto t2 = Clock::now();
    struct Level {
      std::string name;
      std::function<data::Dataset()> make;
    };
    const std::vector<Level> levels = {
        {"random", [&] { return act(0, kRandomSeed, "random", evals.front()); }},
        {"medium", [&] { return act(medium->step, kMediumSeed, "medium", *medium); }},
        {"medium-replay", [&] { return replay(medium->step / per, *medium); }},
        {"expert", [&] { return act(expert.step, kExpertSeed, "expert", expert); }},
        {"medium-expert", [&] { return concatenate(); }},
    };
    for (std::size_t l = 0; l < levels.size(); ++l) {
      const auto& level = levels[l];
      const std::string file = dir_.file(level.name + ".hdf5");
      if (level.name != kLevelNames[l]) throw std::logic_error("odm collect: the levels' order");
      if (!fs::exists(file)) {
        const auto started = Clock::now();
        data::Dataset d = level.make();
        // The row before the file: a process killed between them leaves a row that a resume,
        // seeing no file, drops and writes again.
        log_phase(kPhaseFirstLevel + long(l), double(d.steps()), seconds_since(started), d.statistics.return_mean);
        data::write_d4rl(file, d);
        std::printf("wrote %s: %ld samples, %ld episodes\n", file.c_str(), long(d.steps()), long(d.episodes()));
        kill_point("after writing " + file);
      } else {
        std::printf("%s: written by an earlier run, kept\n", file.c_str());
      }
      if (p_.minari) {
        const std::string folder = dir_.file("minari/" + level.name + "/data");
        const std::string mfile = folder + "/main_data.hdf5";
        if (!fs::exists(mfile)) {
          run::RunDirectory mdir(folder);  // clears a dead run's temporary
          data::write_minari(mfile, data::read_d4rl(file));
          std::printf("wrote %s\n", mfile.c_str());
        }
      }
    }
    const double level_seconds = seconds_since(t2);
    summarize(levels, expert, *medium, train_seconds, eval_seconds, level_seconds);
    return 0;
  }

 private:
  static double seconds_since(Clock::time_point t) {
    return std::chrono::duration<double>(Clock::now() - t).count();
  }

  // collect.txt: a new collection writes it, a resumed one must match it.
  void prepare_folder() {
    const std::string id = dir_.file("collect.txt");
    const bool has = fs::exists(id) || fs::exists(dir_.file("pioneer"));
    if (p_.resume) {
      const std::string saved = read_text(id);
      if (saved != p_.identity) {
        std::istringstream a(saved), b(p_.identity);
        std::string la, lb;
        while (true) {
          const bool ga = bool(std::getline(a, la)), gb = bool(std::getline(b, lb));
          if (!ga && !gb) break;
          if (!ga || !gb || la != lb)
            throw ValueError("--resume " + p_.out + ": the collection was started with '" +
                             (ga ? la : std::string("(nothing)")) + "', this command says '" +
                             (gb ? lb : std::string("(nothing)")) + "'; give the flags of the first run");
        }
      }
      return;
    }
    if (has && !p_.overwrite)
      throw ValueError(p_.out + " already holds a collection; continue it with --resume " + p_.out +
                       ", replace it with --overwrite, or give another --out");
    if (has) {  // --overwrite: only what a collection writes
      for (const char* f : {"pioneer", "minari", "collect.txt", "snapshots.csv", "summary.txt", "progress.csv", "random.hdf5",
                            "medium.hdf5", "medium-replay.hdf5", "expert.hdf5", "medium-expert.hdf5"})
        fs::remove_all(dir_.file(f));
    }
    io::write_file_atomically(id, p_.identity);
  }

  io::Metadata snapshot_metadata(long step) const {
    io::Metadata m = {{"odm.body", p_.body}, {"odm.algo", "ppo"}, {"odm.preset", p_.label},
                      {"odm.config", stored_text(s_, p_.label)}, {"odm.timesteps", std::to_string(step)}};
    m.merge(run::normaliser_entries("odm.obs_norm", obs_.state()));
    return m;
  }

  // Trains the pioneer (or continues it from its checkpoint); returns its final step.
  long train() {
    run::RunDirectory& pd = *pioneer_dir_;
    const std::string done = pd.file("trained.txt"), ckpt = pd.file("checkpoint.safetensors");
    if (fs::exists(done)) {
      const long step = std::stol(read_text(done));
      std::printf("pioneer: trained by an earlier run (%ld steps)\n", step);
      return step;
    }
    std::mt19937_64 init{std::uint64_t(s_.seed)};
    policy_.reset(init);
    auto with_venv = [&](auto&& f) {
      if (config_.normalize_observations && config_.normalize_rewards) return f(reward_);
      if (config_.normalize_observations) return f(obs_);
      if (config_.normalize_rewards)
        throw std::invalid_argument("reward normalisation without observation normalisation is not "
                                    "offered by this trainer; set both or neither");
      return f(recorder_);
    };
    return with_venv([&](auto& venv) -> long {
      rl::Ppo ppo(venv, policy_, config_, std::uint64_t(s_.seed));
      auto save = [&] {
        log_->sync();
        io::Metadata meta = snapshot_metadata(ppo.timesteps());
        meta.emplace(run::kRunStateKey, run::save_run_state(ppo, venv));
        io::save_checkpoint<float>(ckpt, policy_, ppo.optimizer(), meta);
      };
      if (fs::exists(ckpt)) {
        const auto meta = run::RunMetadata::read(ckpt);
        io::load_checkpoint<float>(ckpt, policy_, ppo.optimizer());
        if (!run::restore_run_state(meta, ppo, venv))
          throw ValueError(ckpt + ": holds no run state, so the pioneer cannot continue exactly");
        // What a dead process wrote after its last checkpoint is written again, identically.
        for (const auto& [it, f] : numbered_files(pd.path(), "rollout-", ".bin"))
          if (it > ppo.iteration()) fs::remove(f);
        for (const auto& [st, f] : numbered_files(pd.path(), "snapshot-", ".safetensors"))
          if (st > ppo.timesteps()) fs::remove(f);
        log_->resume(double(ppo.iteration()));
        std::printf("pioneer: continues from step %ld (%s)\n", ppo.timesteps(), ckpt.c_str());
      } else {
        for (const auto& [it, f] : numbered_files(pd.path(), "rollout-", ".bin")) fs::remove(f);
        for (const auto& [st, f] : numbered_files(pd.path(), "snapshot-", ".safetensors")) fs::remove(f);
        io::save_checkpoint<float>(pd.file(snapshot_name(0)), policy_, snapshot_metadata(0));  // random
        log_->start();
      }
      log_open_ = true;
      const long first = ppo.timesteps(), per = s_.envs * long(config_.steps_per_env);
      const long last = first + (s_.steps > first ? (s_.steps - first + per - 1) / per : 0) * per;
      std::printf("pioneer: PPO on %s to step %ld, %ld copies x %ld steps per iteration, %ld threads; "
                  "a snapshot every %ld steps\n", p_.body.c_str(), last, s_.envs, long(config_.steps_per_env),
                  s_.threads, p_.snapshot_every);
      run::StopSignal stop;
      io::Progress progress(std::max(last - first, 1L), "pioneer", 1.0);
      long next_snapshot = (first / p_.snapshot_every + 1) * p_.snapshot_every;
      if (first < s_.steps) {
        ppo.learn(s_.steps, [&](const rl::IterationStats& st) {
          write_rollout(pd.file(rollout_name(st.iteration)), recorder_.rollout());
          recorder_.clear();
          log_->append(CollectRow{st});
          kill_point("pioneer iteration " + std::to_string(st.iteration));
          if (st.total_timesteps >= next_snapshot || st.total_timesteps >= s_.steps) {
            io::save_checkpoint<float>(pd.file(snapshot_name(st.total_timesteps)), policy_,
                                       snapshot_metadata(st.total_timesteps));
            kill_point("after snapshot " + std::to_string(st.total_timesteps));
            save();
            next_snapshot = (st.total_timesteps / p_.snapshot_every + 1) * p_.snapshot_every;
          }
          progress.update(st.total_timesteps - first, {{"ep_rew_mean", st.ep_rew_mean}, {"ep_len", st.ep_len_mean}});
          return !stop.requested();
        });
      }
      if (stop.requested()) {
        save();
        std::printf("stopped by %s at pioneer step %ld (checkpoint saved)\n", stop.name(), ppo.timesteps());
        throw Stopped{stop.signal()};
      }
      io::write_file_atomically(done, std::to_string(ppo.timesteps()) + "\n");
      std::printf("pioneer: trained, %ld steps, ep_rew_mean %.2f\n", ppo.timesteps(), ppo.stats().ep_rew_mean);
      return ppo.timesteps();
    });
  }

  // Loads snapshot `step` into `policy` and `norm`; returns the file's name.
  template <class Norm>
  std::string load_snapshot(long step, CollectPolicy& policy, Norm& norm) {
    const std::string f = pioneer_dir_->file(snapshot_name(step));
    const io::Metadata meta = io::load_checkpoint<float>(f, policy, io::LoadOptions{.allow_extra = true});
    norm.load_state(run::RunMetadata(meta, f).normaliser("odm.obs_norm", raw_.morphology().flat_obs_size()));
    norm.set_training(false);
    return f;
  }

  // Every snapshot's stochastic return (acting as the levels act), kept in snapshots.csv.
  std::vector<Evaluated> evaluate_snapshots() {
    const std::string csv = dir_.file("snapshots.csv");
    if (fs::exists(csv)) return read_evaluations(csv);
    const auto snaps = numbered_files(pioneer_dir_->path(), "snapshot-", ".safetensors");
    const Index copies = Index(std::min<long>(p_.snapshot_episodes, 16));
    env::VectorEnv<E> raw(b_.make, copies, int(s_.threads));
    env::NormalizeObservation<env::VectorEnv<E>> norm(raw, config_.normalization_clip);
    CollectPolicy policy(raw.morphology(), s_.policy);
    rl::GaussianActor<CollectPolicy> actor(policy, copies);
    std::vector<Evaluated> out;
    run::StopSignal stop;
    io::Progress progress(long(snaps.size()), "evaluate snapshots", 1.0);
    const auto started = Clock::now();
    double steps = 0;
    for (const auto& [step, file] : snaps) {
      if (stop.requested()) throw Stopped{stop.signal()};
      load_snapshot(step, policy, norm);
      const std::uint64_t seed = std::uint64_t(s_.seed) + kEvalSeed;
      const rl::EvaluationResult r = config_.normalize_observations
                                         ? rl::evaluate(norm, actor, p_.snapshot_episodes, seed, false)
                                         : rl::evaluate(raw, actor, p_.snapshot_episodes, seed, false);
      out.push_back({step, r.mean_return, r.std_return, r.mean_length});
      steps += std::round(r.mean_length * double(p_.snapshot_episodes));
      progress.update(long(out.size()), {{"step", double(step)}, {"return", r.mean_return}});
    }
    log_phase(kPhaseEvaluation, steps, seconds_since(started), out.back().return_mean);  // before the file: see run()
    io::write_file_atomically(csv, evaluations_text(out));
    return out;
  }

  void log_phase(long phase, double steps, double seconds, double return_mean) {
    CollectRow r;
    r.ppo.iteration = final_iteration_ + phase;
    r.phase = phase, r.steps = steps, r.seconds = seconds, r.return_mean = return_mean;
    log_->append(r);
    log_->sync();
  }

  std::string pioneer_text(const std::string& level, const Evaluated& e, const std::string& how) const {
    return "odm collect " + level + ": PPO-MLP pioneer (" + p_.label + ", seed " + std::to_string(s_.seed) +
           ") at step " + std::to_string(e.step) + ", evaluated return " + mean_std(e.return_mean, e.return_std) +
           " over " + std::to_string(p_.snapshot_episodes) + " stochastic episodes; " + how;
  }

  // level_steps steps of snapshot `step`, actions sampled from the policy (as D4RL's), raw
  // observations stored; copy c fills its share of the rows in order.
  data::Dataset act(long step, std::uint64_t seed_offset, const std::string& level, const Evaluated& e) {
    const Index copies = s_.envs;
    env::VectorEnv<E> raw(b_.make, copies, int(s_.threads));
    env::NormalizeObservation<env::VectorEnv<E>> norm(raw, config_.normalization_clip);
    CollectPolicy policy(raw.morphology(), s_.policy);
    load_snapshot(step, policy, norm);
    rl::GaussianActor<CollectPolicy> actor(policy, copies);
    const Index N = p_.level_steps;
    const env::PhysicsSize ps = env::physics_size_of(raw);
    data::Dataset d = empty_dataset(raw.morphology(), N, ps);
    std::vector<double> scratch(std::size_t(ps.positions + ps.velocities));
    std::vector<Index> at(static_cast<std::size_t>(copies)), end(static_cast<std::size_t>(copies));
    for (Index c = 0, offset = 0; c < copies; ++c) {
      at[std::size_t(c)] = offset;
      offset += N / copies + (c < N % copies ? 1 : 0);
      end[std::size_t(c)] = offset;
    }
    const std::uint64_t seed = std::uint64_t(s_.seed) + seed_offset;
    std::mt19937_64 rng(seed);
    norm.reset(seed);
    RowMatrix<double> actions, before(copies, raw.morphology().flat_obs_size());
    run::StopSignal stop;
    io::Progress progress(long(N), "level " + level, 1.0);
    Index filled = 0;
    bool killed_halfway = false;
    while (filled < N) {
      if (stop.requested()) throw Stopped{stop.signal()};
      actor.act(config_.normalize_observations ? norm.flat_observations() : raw.flat_observations(), rng, false,
                actions);
      rl::clip_to_bounds(raw.morphology(), actions);
      before = raw.flat_observations();  // same size: no allocation
      if constexpr (env::VectorWithPhysicsState<env::VectorEnv<E>>)  // the states `before` was made in
        for (Index c = 0; c < copies; ++c)
          if (const Index row = at[std::size_t(c)]; row < end[std::size_t(c)])
            env::physics_state_as_float(raw, c, scratch, d.qpos.row(row).data(), d.qvel.row(row).data());
      norm.step(actions);
      for (Index c = 0; c < copies; ++c) {
        Index& row = at[std::size_t(c)];
        if (row >= end[std::size_t(c)]) continue;
        d.observations.row(row) = before.row(c).cast<float>();
        d.actions.row(row) = actions.row(c).cast<float>();
        d.rewards[row] = float(raw.reward(c));
        d.terminals[std::size_t(row)] = raw.terminated(c) ? 1 : 0;
        d.timeouts[std::size_t(row)] = !raw.terminated(c) && raw.truncated(c) ? 1 : 0;
        if (raw.done(c)) d.next_observations.row(row) = raw.final_observation(c).flat.transpose().template cast<float>();
        else d.next_observations.row(row) = raw.flat_observations().row(c).template cast<float>();
        ++row, ++filled;
      }
      if (!killed_halfway && filled >= N / 2) killed_halfway = true, kill_point("halfway through level " + level);
      progress.update(long(filled));
    }
    end_streams(d, end);
    d.pioneer = pioneer_text(level, e, std::to_string(N) + " steps, actions sampled from the policy, seed " +
                                           std::to_string(seed) + ", " + std::to_string(copies) + " copies");
    d.finish(level);
    return d;
  }

  // Every rollout the pioneer saw up to (and with) iteration m, each copy's in order.
  data::Dataset replay(long m, const Evaluated& medium) {
    const Index copies = s_.envs, T = config_.steps_per_env;
    data::Dataset d = empty_dataset(raw_.morphology(), copies * T * Index(m), env::physics_size_of(raw_));
    std::vector<Index> at(static_cast<std::size_t>(copies)), end(static_cast<std::size_t>(copies));
    for (Index c = 0; c < copies; ++c) at[std::size_t(c)] = c * T * Index(m), end[std::size_t(c)] = (c + 1) * T * Index(m);
    io::Progress progress(m, "level medium-replay", 1.0);
    for (long it = 1; it <= m; ++it) {
      read_rollout_into(pioneer_dir_->file(rollout_name(it)), copies, T, d, at);
      progress.update(it);
    }
    end_streams(d, end);
    d.pioneer = pioneer_text("medium-replay", medium, "every rollout of its training until then: " +
                                                          std::to_string(m) + " iterations of " + std::to_string(copies) +
                                                          " copies x " + std::to_string(T) + " steps");
    d.finish("medium-replay");
    return d;
  }

  // D4RL's medium-expert: medium's rows, then expert's.
  data::Dataset concatenate() {
    const data::Dataset a = data::read_d4rl(dir_.file("medium.hdf5")), b = data::read_d4rl(dir_.file("expert.hdf5"));
    if (a.qpos.cols() != b.qpos.cols() || a.qvel.cols() != b.qvel.cols())  // written by two versions of odm
      throw ValueError(dir_.file("medium.hdf5") + " holds physics states of widths " + std::to_string(a.qpos.cols()) +
                       ", " + std::to_string(a.qvel.cols()) + " and expert.hdf5 of " + std::to_string(b.qpos.cols()) +
                       ", " + std::to_string(b.qvel.cols()) + "; remove both to collect them again");
    data::Dataset d = empty_dataset(a.body, a.steps() + b.steps(), {a.qpos.cols(), a.qvel.cols()});
    auto put = [&](const data::Dataset& x, Index at) {
      d.observations.middleRows(at, x.steps()) = x.observations;
      d.actions.middleRows(at, x.steps()) = x.actions;
      d.next_observations.middleRows(at, x.steps()) = x.next_observations;
      d.rewards.segment(at, x.steps()) = x.rewards;
      std::copy(x.terminals.begin(), x.terminals.end(), d.terminals.begin() + at);
      std::copy(x.timeouts.begin(), x.timeouts.end(), d.timeouts.begin() + at);
      if (d.qpos.rows() > 0) d.qpos.middleRows(at, x.steps()) = x.qpos;
      if (d.qvel.rows() > 0) d.qvel.middleRows(at, x.steps()) = x.qvel;
    };
    put(a, 0);
    put(b, a.steps());
    end_streams(d, {a.steps()});
    d.pioneer = "odm collect medium-expert: medium.hdf5 then expert.hdf5. medium: " + a.pioneer + ". expert: " + b.pioneer;
    d.finish("medium-expert");
    return d;
  }

  template <class Levels>
  void summarize(const Levels& levels, const Evaluated& expert, const Evaluated& medium, double train_s,
                 double eval_s, double level_s) {
    std::string s = "body " + p_.body + ", pioneer " + p_.label + ", seed " + std::to_string(s_.seed) +
                    ", level steps " + std::to_string(p_.level_steps) + "\n";
    s += "| level | samples | episodes | return | length |\n|---|---|---|---|---|\n";
    double medium_return = 0, expert_return = 0;
    for (const auto& level : levels) {
      const data::Dataset d = data::read_d4rl(dir_.file(level.name + ".hdf5"));
      const data::Statistics& st = d.statistics;
      s += "| " + level.name + " | " + std::to_string(d.steps()) + " | " + std::to_string(st.episodes) + " | " +
           mean_std(st.return_mean, st.return_std) + " | " + mean_std(st.length_mean, st.length_std) + " |\n";
      if (level.name == "medium") medium_return = st.return_mean;
      if (level.name == "expert") expert_return = st.return_mean;
    }
    char line[400];
    std::snprintf(line, sizeof line,
                  "pioneer's final policy: evaluated return %s; medium snapshot at step %ld: %s\n"
                  "medium level's return / (expert level's / 3) = %.3f (within 25%%: %s)\n"
                  "wall time in this process: pioneer %.1f s, snapshot evaluation %.1f s, levels %.1f s\n",
                  mean_std(expert.return_mean, expert.return_std).c_str(), medium.step,
                  mean_std(medium.return_mean, medium.return_std).c_str(), medium_return / (expert_return / 3),
                  std::abs(medium_return / (expert_return / 3) - 1) <= 0.25 ? "yes" : "no", train_s, eval_s, level_s);
    s += line;
    io::write_file_atomically(dir_.file("summary.txt"), s);
    std::fputs(s.c_str(), stdout);
  }

  const Body<E>& b_;
  const Plan& p_;
  const TrainSettings& s_;
  const rl::PpoConfig& config_;
  env::VectorEnv<E> raw_;
  RolloutRecorder<env::VectorEnv<E>> recorder_;
  env::NormalizeObservation<RolloutRecorder<env::VectorEnv<E>>> obs_;
  env::ScaleReward<env::NormalizeObservation<RolloutRecorder<env::VectorEnv<E>>>> reward_;
  CollectPolicy policy_;
  run::RunDirectory dir_;
  std::optional<run::RunDirectory> pioneer_dir_;
  std::optional<run::ProgressLog<CollectRow>> log_;
  bool log_open_ = false;     // started or resumed by this process
  long final_iteration_ = 0;  // the pioneer's last iteration: phase rows are keyed after it
};

const char* kCollectUsage =
    "odm collect: train a PPO pioneer on a body and write D4RL's five levels of its data as HDF5\n\n"
    "usage: odm collect --body B [--out DIR] [--level-steps N] [--minari] [any odm train setting]\n"
    "       odm collect --body B --resume DIR     (continue a killed or interrupted collection)\n"
    "Levels (docs/datasets.md): expert (N steps of the final policy), medium (N steps of the\n"
    "snapshot whose evaluated return is nearest a third of the final policy's), medium-replay (every\n"
    "rollout the pioneer saw until that snapshot), medium-expert (both), random (N steps of the\n"
    "untrained policy). Actions are sampled from the policy; observations are stored raw.\n"
    "The pioneer trains with the body's settings file and every odm train flag below.\n\n";

Plan make_plan(const TrainCommandLine& cl) {
  Plan p;
  p.body = body_name(cl.flag("body", ""), cl.flag("unimal", ""));
  const std::string preset = cl.flag("preset", "sb3");
  rl::ppo_preset(preset);  // named if unknown
  p.settings.reset(preset);
  p.label = preset;
  // A pioneer's settings make its datasets: without the settings folder (an odm binary copied
  // away from it, say) a body's tuned file would be skipped without a word, so say so and stop.
  const bool body_settings = cl.flag_switch("body_settings", true);
  if (body_settings && preset == "sb3" && body_settings_dir().empty() &&
      !p.body.starts_with(kUnimalPrefix))
    throw std::invalid_argument(
        "no settings folder found (looked in $ODM_SETTINGS_DIR, then settings/ beside the odm "
        "binary, then ../share/odm/settings): the pioneer for '" + p.body +
        "' would train without the body's tuned settings file; set ODM_SETTINGS_DIR to odm's "
        "examples/trainer/settings, or pass --body-settings false to train with the preset's defaults");
  if (const std::string file = body_settings_file(p.body); !file.empty() && preset == "sb3" && body_settings) {
    p.settings.apply(read_settings_file(file, "body file " + file, "body settings"));
    p.label += " + " + fs::path(file).filename().string();
  }
  if (cl.flags.count("config")) {
    const std::string path = cl.flags.at("config");
    p.settings.apply(read_settings_file(path, "config " + path, "--config"));
    p.label += " + " + path;
  }
  p.settings.apply(cl.settings);
  for (const auto& e : cl.settings.entries)
    if (e.setting->scope == Scope::stored) {
      p.label += " + flags";
      break;
    }
  p.settings.values().ppo.preset_name = p.label;
  p.settings.values().ppo.validate();
  const std::string stem = p.body.starts_with(kUnimalPrefix)
                               ? "unimal-" + fs::path(p.body.substr(std::strlen(kUnimalPrefix))).stem().string()
                               : p.body;
  const std::string resume = cl.flag("resume", ""), out = cl.flag("out", "");
  if (!resume.empty() && !out.empty() && fs::path(resume).lexically_normal() != fs::path(out).lexically_normal())
    throw std::invalid_argument("--resume " + resume + " and --out " + out + " name different folders");
  p.resume = !resume.empty();
  p.overwrite = cl.flag_switch("overwrite", false);
  if (p.resume && p.overwrite) throw std::invalid_argument("--resume and --overwrite contradict each other");
  if (p.resume && !fs::exists(fs::path(resume) / "collect.txt"))  // before any folder is made
    throw std::invalid_argument("--resume " + resume + ": no collection there (no collect.txt); "
                                "start one with --out instead");
  p.out = !resume.empty() ? resume : !out.empty() ? out : "runs/pioneers/" + stem;
  p.minari = cl.flag_switch("minari", false);
  p.level_steps = whole_flag(cl, "level_steps", 1'000'000, 1, 1e9);
  p.snapshot_every = whole_flag(cl, "snapshot_every", 20'000, 1, 1e10);
  p.snapshot_episodes = whole_flag(cl, "snapshot_episodes", 10, 1, 10000);
  g_kill_at = whole_flag(cl, "debug_kill_at", 0, 0, 1e12);
  if (cl.flags.count("debug_inject_nan")) throw std::invalid_argument("--debug-inject-nan is odm train's, not odm collect's");
  const TrainSettings& s = p.settings.values();
  const long per = s.envs * long(s.ppo.steps_per_env);
  const long last = (s.steps + per - 1) / per * per, first_snapshot = (p.snapshot_every + per - 1) / per * per;
  if (first_snapshot >= last)
    throw std::invalid_argument("--snapshot-every " + std::to_string(p.snapshot_every) + ": the pioneer's first snapshot "
                                "would be at step " + std::to_string(first_snapshot) + ", not before its last step " +
                                std::to_string(last) + " (--steps " + std::to_string(s.steps) + ", " +
                                std::to_string(per) + " steps per iteration), so no medium policy could be chosen; "
                                "give a smaller --snapshot-every or a larger --steps");
  p.identity = "body = " + p.body + "\nlevel_steps = " + std::to_string(p.level_steps) +
               "\nsnapshot_every = " + std::to_string(p.snapshot_every) +
               "\nsnapshot_episodes = " + std::to_string(p.snapshot_episodes) +
               "\nminari = " + (p.minari ? "true" : "false") + "\nsteps = " + std::to_string(s.steps) +
               "\nenvs = " + std::to_string(s.envs) + "\nseed = " + std::to_string(s.seed) + "\n" +
               stored_text(s, p.label);
  return p;
}

// FNV-1a over the columns' bytes: two files' data are bit for bit equal when these agree.
std::uint64_t digest(const data::Dataset& d) {
  std::uint64_t h = 1469598103934665603ull;
  auto add = [&](const void* p, std::size_t n) {
    const auto* b = static_cast<const unsigned char*>(p);
    for (std::size_t i = 0; i < n; ++i) h = (h ^ b[i]) * 1099511628211ull;
  };
  add(d.observations.data(), std::size_t(d.observations.size()) * 4);
  add(d.actions.data(), std::size_t(d.actions.size()) * 4);
  add(d.rewards.data(), std::size_t(d.rewards.size()) * 4);
  add(d.terminals.data(), d.terminals.size());
  add(d.timeouts.data(), d.timeouts.size());
  add(d.next_observations.data(), std::size_t(d.next_observations.size()) * 4);
  return h;
}

}  // namespace

int collect(int argc, char** argv) {
  const TrainCommandLine cl = parse_train_command_line(argc, argv, /*collect=*/true);
  if (cl.help) {
    std::fputs(kCollectUsage, stdout);
    std::fputs(train_help(known_bodies()).c_str(), stdout);
    return 0;
  }
  const Plan plan = make_plan(cl);
  try {
    return with_body(plan.body, [&]<class E>(const Body<E>& b) -> int {
      Collection<E> c(b, plan);
      return c.run();
    });
  } catch (const Stopped& s) {  // whatever was finished is kept; a half-made level is not
    std::printf("odm collect: stopped by a signal; continue with --resume %s\n", plan.out.c_str());
    return 128 + s.signal;
  }
}

int dataset_command(int argc, char** argv) {
  const std::string usage =
      "odm dataset info FILE [--body B | --unimal F]: samples, episodes, return and length of a dataset file\n"
      "(D4RL layout or Minari's main_data.hdf5; a file without odm's metadata needs its body)";
  if (argc < 2 || std::strcmp(argv[1], "--help") == 0 || std::strcmp(argv[1], "-h") == 0) {
    std::printf("%s\n", usage.c_str());
    return argc < 2 ? 2 : 0;
  }
  if (std::strcmp(argv[1], "info") != 0)
    throw std::invalid_argument("unknown subcommand '" + printable(argv[1]) + "' (known: info)");
  if (argc < 3 || std::string(argv[2]).starts_with("--"))
    throw std::invalid_argument("info: needs a FILE (" + usage + ")");
  const std::string file = argv[2];
  Cli cli(argc - 2, argv + 2, usage);
  const std::string body_flag = cli.text("body", ""), unimal = cli.text("unimal", "");
  if (!cli.finish()) return 0;
  if (const std::string why = io::unreadable_reason(file); !why.empty()) throw std::invalid_argument(why);
  std::optional<env::Morphology> body;
  if (!body_flag.empty() || !unimal.empty())
    with_body(body_name(body_flag, unimal), [&]<class E>(const Body<E>& b) {
      body = b.make(0).morphology();
      return 0;
    });
  bool d4rl = false;
  {
    const data::h5::File f = data::h5::File::open(file);
    d4rl = data::h5::exists(f.id.get(), "observations");
    if (!d4rl && !data::h5::exists(f.id.get(), "episode_0"))
      throw ValueError(file + ": neither D4RL's layout (no 'observations') nor Minari's (no 'episode_0')");
  }
  const env::Morphology* given = body ? &*body : nullptr;
  const data::Dataset d = d4rl ? data::read_d4rl(file, given) : data::read_minari(file, given);
  const data::Statistics& s = d.statistics;
  const env::Morphology& m = d.body;
  std::printf("file: %s\nlayout: %s\nbody: %s (K %ld, n %ld, m %ld, x %ld; n_s %ld, n_a %ld)%s\n", file.c_str(),
              d4rl ? "D4RL" : "Minari", m.name.c_str(), long(m.joints), long(m.obs_per_joint), long(m.act_per_joint),
              long(m.extero), long(m.flat_obs_size()), long(m.flat_action_size()),
              given ? " (given)" : " (from the file)");
  std::printf("pioneer: %s\n", d.pioneer.empty() ? "(not recorded)" : d.pioneer.c_str());
  std::printf("samples: %ld\nepisodes: %ld\nreturn: %s\nlength: %s\n", long(d.steps()), long(s.episodes),
              mean_std(s.return_mean, s.return_std).c_str(), mean_std(s.length_mean, s.length_std).c_str());
  if (d.qpos.rows() > 0 || d.qvel.rows() > 0)
    std::printf("infos: qpos %ld x %ld, qvel %ld x %ld (the physics state of each observation)\n", long(d.qpos.rows()),
                long(d.qpos.cols()), long(d.qvel.rows()), long(d.qvel.cols()));
  else
    std::printf("infos: none (no physics states)\n");
  std::printf("digest: %016llx (FNV-1a of observations, actions, rewards, terminals, timeouts, next_observations)\n",
              static_cast<unsigned long long>(digest(d)));
  return 0;
}

}  // namespace odm::examples
