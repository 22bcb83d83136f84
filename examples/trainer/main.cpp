// odm: the example trainer. Subcommands:
//
//   odm train --body reacher2 --algo ppo --steps 200000 --seed 0 --envs 8 --preset sb3 --out runs/r2
//   odm train ... --resume runs/r2/checkpoint.safetensors      (continue a run)
//   odm eval  --checkpoint runs/r2/checkpoint.safetensors --episodes 20 [--stochastic 1]
//   odm eval  --body reacher2 --algo random --episodes 20       (the Random baseline)
//   odm train --body hopper --config scripts/results/hopper.cfg --steps 1000000 --envs 2
//   odm train --unimal path/to/unimal.xml --steps 1000000       (MuJoCo builds only)
//
// While training it prints one progress line (steps, steps/s, ETA, recent mean return), writes
// <out>/progress.csv (SB3's column names) every iteration, a checkpoint every --checkpoint-every
// steps (parameters, Adam state, normaliser statistics, counters, RNG, settings) and at the end,
// and <out>/learning_curve.svg. Ctrl-C ends the current iteration, saves a checkpoint and exits.
// A checkpoint also holds the run state (odm.run_state: every environment copy's physics, RNGs
// and counters, the normalisers, PPO's counters, RNG and recent episodes), so --resume continues
// the run bit for bit: the final checkpoint equals an uninterrupted run's (docs/design/0038).
// Bodies: the pure C++ planar reachers (reacher2 .. reacher8), and, when examples/mujoco is built
// (ODM_TRAINER_MUJOCO), the Gymnasium v4 MuJoCo bodies by name and Unimal MJCF files (--unimal).
// The train/eval code is templated on the environment type; with_body() dispatches once on the
// name, so there are two instantiations (PlanarReacher, MujocoEnv) and no per-step indirection.
#include <charconv>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <functional>
#include <limits>
#include <type_traits>
#include <fstream>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "../common/cli.hpp"
#include "config_text.hpp"
#include "odm/env/normalize_observation.hpp"
#include "odm/env/planar_reacher.hpp"
#include "odm/env/scale_reward.hpp"
#include "odm/env/snapshot.hpp"
#include "odm/env/time_limit.hpp"
#include "odm/env/vector_env.hpp"
#include "odm/io/checkpoint.hpp"
#include "odm/io/progress.hpp"
#include "odm/io/svg_plot.hpp"
#include "odm/rl/evaluate.hpp"
#include "odm/rl/mlp_actor_critic.hpp"
#include "odm/rl/ppo.hpp"
#include "odm/rl/random_policy.hpp"
#ifdef ODM_TRAINER_MUJOCO
#include "odm_mujoco/bodies.hpp"
#include "odm_mujoco/unimal.hpp"
#endif

namespace {

using namespace odm;
using Reacher = env::TimeLimit<env::PlanarReacher>;
using Policy = rl::MlpActorCritic<float>;

volatile std::sig_atomic_t g_interrupted = 0;
extern "C" void on_interrupt(int) { g_interrupted = 1; }

// A body the trainer can run: the name its checkpoints record, and how to make copy i.
template <class E>
struct Body {
  std::string name;
  std::function<E(Index)> make;
};

// "reacher2" .. "reacher8", with "_passive" for the masked variant (last joint unactuated).
bool reacher_config(const std::string& name, env::PlanarReacherConfig& config) {
  std::string rest = name;
  if (rest.ends_with("_passive")) config.passive_wrist = true, rest.resize(rest.size() - 8);
  if (rest.size() == 8 && rest.starts_with("reacher") && rest[7] >= '2' && rest[7] <= '8') {
    config.links = rest[7] - '0';
    return true;
  }
  return false;
}

constexpr const char* kUnimalPrefix = "unimal:";  // body name of a Unimal file: unimal:<path>

std::string known_bodies() {
  std::string known = "reacher2 .. reacher8, each also as reacherN_passive";
#ifdef ODM_TRAINER_MUJOCO
  for (const char* n : mujoco::gym_task_names()) known += std::string(", ") + n;
  known += "; or --unimal <file.xml>";
#else
  known += "; the MuJoCo bodies need the trainer built with examples/mujoco (libmujoco-dev)";
#endif
  return known;
}

// Calls f(Body<E>) with the environment type the name selects; f's result is returned.
template <class F>
int with_body(const std::string& name, F&& f) {
  if (env::PlanarReacherConfig config; reacher_config(name, config))
    return f(Body<Reacher>{name, [config](Index) { return Reacher(env::PlanarReacher{config}, 50); }});
  if (name.starts_with(kUnimalPrefix)) {
    const std::string file = name.substr(std::string(kUnimalPrefix).size());
#ifdef ODM_TRAINER_MUJOCO
    if (!std::filesystem::exists(file))
      throw std::invalid_argument("--unimal: no file '" + file + "'");
    return f(Body<mujoco::MujocoEnv>{name, mujoco::unimal_env_factory(file)});
#else
    throw std::invalid_argument("--unimal " + file + ": this odm was built without MuJoCo");
#endif
  }
#ifdef ODM_TRAINER_MUJOCO
  for (const char* n : mujoco::gym_task_names())
    if (name == n) return f(Body<mujoco::MujocoEnv>{name, mujoco::gym_env_factory(name)});
#endif
  throw std::invalid_argument("--body: unknown body '" + name + "' (known: " + known_bodies() + ")");
}

// The vector environment and its normalisers (observation, then reward) for body type E.
template <class E>
struct Envs {
  using Vec = env::VectorEnv<E>;
  using ObsNorm = env::NormalizeObservation<Vec>;
  using RewardNorm = env::ScaleReward<ObsNorm>;
  Envs(const Body<E>& body, Index copies, int threads, const rl::PpoConfig& c)
      : raw(body.make, copies, threads),
        obs(raw, c.normalization_clip),
        reward(obs, c.gamma, c.normalization_clip) {}
  Vec raw;
  ObsNorm obs;
  RewardNorm reward;
};

std::string rng_text(const std::mt19937_64& rng) {
  std::ostringstream os;
  os << rng;
  return os.str();
}
io::Metadata read_metadata(const std::string& path) {
  const auto file = io::SafetensorsFile::read(path);
  return io::Metadata(file.metadata().begin(), file.metadata().end());
}
const std::string& need(const io::Metadata& m, const std::string& key, const std::string& file) {
  const auto it = m.find(key);
  if (it == m.end()) throw std::invalid_argument(file + ": not an odm trainer checkpoint (no '" + key + "')");
  return it->second;
}
io::Metadata normaliser_metadata(const std::string& prefix, const env::RunningMeanStd::State& s) {
  auto vec = [](const Eigen::VectorXd& v) { return std::vector<double>(v.data(), v.data() + v.size()); };
  return {{prefix + ".mean", io::encode_numbers(vec(s.mean))},
          {prefix + ".var", io::encode_numbers(vec(s.var))},
          {prefix + ".count", io::encode_numbers({s.count})}};
}
env::RunningMeanStd::State normaliser_state(const io::Metadata& m, const std::string& prefix) {
  env::RunningMeanStd::State s;
  const auto mean = io::decode_numbers(m, prefix + ".mean"), var = io::decode_numbers(m, prefix + ".var");
  s.mean = Eigen::Map<const Eigen::VectorXd>(mean.data(), Index(mean.size()));
  s.var = Eigen::Map<const Eigen::VectorXd>(var.data(), Index(var.size()));
  s.count = io::decode_numbers(m, prefix + ".count").at(0);
  return s;
}

// Writes to a temporary file and renames it over the old one: a crash mid-write keeps the last
// good checkpoint.
template <class Ppo, class E>
void save(const std::filesystem::path& path, Policy& policy, Ppo& ppo, const Envs<E>& envs,
          const std::string& body, std::uint64_t seed, const std::string& run_state) {
  io::Metadata meta = {{"odm.body", body},
                       {"odm.algo", "ppo"},
                       {"odm.preset", ppo.config().preset_name},
                       {"odm.config", examples::config_to_text(ppo.config())},
                       {"odm.seed", std::to_string(seed)},
                       {"odm.iteration", std::to_string(ppo.iteration())},
                       {"odm.timesteps", std::to_string(ppo.timesteps())},
                       {"odm.n_updates", std::to_string(ppo.stats().n_updates)},
                       {"odm.rng", rng_text(ppo.rng())}};
  if (!run_state.empty()) meta.emplace("odm.run_state", run_state);
  meta.merge(normaliser_metadata("odm.obs_norm", envs.obs.state()));
  meta.merge(normaliser_metadata("odm.reward_norm", envs.reward.state()));
  const auto tmp = path.string() + ".tmp";
  io::save_checkpoint<float>(tmp, policy, ppo.optimizer(), meta);
  std::filesystem::rename(tmp, path);
}

// Continues <out>/progress.csv for a resumed run: the header, then the rows up to the checkpoint's
// iteration (rows a run wrote after its last checkpoint, before it died, are dropped: the resumed
// run does those iterations again); their points start the learning curve.
void continue_log(const std::filesystem::path& file, const char* header, long iteration,
                  std::vector<double>& xs, std::vector<double>& ys) {
  // A whole field as a number; a row that is not one is an error naming the line.
  auto number = [&](const std::string& f, std::size_t line, auto& out) {
    const auto r = std::from_chars(f.data(), f.data() + f.size(), out);
    if (r.ec != std::errc() || r.ptr != f.data() + f.size())
      throw std::invalid_argument(file.string() + ":" + std::to_string(line) + ": '" + f +
                                  "' is not a number; fix or remove the row to resume");
  };
  std::vector<std::string> kept;
  std::ifstream in(file);
  std::size_t line_no = 0;
  for (std::string line; std::getline(in, line);) {
    ++line_no;
    if (line.empty() || line.starts_with("time/")) continue;  // the header
    std::vector<std::string> f;
    std::stringstream fields(line);
    for (std::string x; std::getline(fields, x, ',');) f.push_back(x);
    if (f.size() < 5)
      throw std::invalid_argument(file.string() + ":" + std::to_string(line_no) + ": " +
                                  std::to_string(f.size()) + " columns, not a progress row");
    long it = 0;
    double steps = 0, ret = 0;
    number(f[0], line_no, it);
    number(f[1], line_no, steps);
    if (it > iteration) continue;
    kept.push_back(line);
    if (f[4] == "nan" || f[4] == "-nan") continue;  // no episode had ended yet
    number(f[4], line_no, ret);
    xs.push_back(steps), ys.push_back(ret);
  }
  in.close();
  const auto tmp = file.string() + ".tmp";
  {
    std::ofstream out(tmp);
    out << header << "\n";
    for (const std::string& line : kept) out << line << "\n";
  }
  std::filesystem::rename(tmp, file);
}

const char* kColumns =
    "time/iterations,time/total_timesteps,time/fps,time/time_elapsed,rollout/ep_rew_mean,"
    "rollout/ep_len_mean,train/approx_kl,train/clip_fraction,train/clip_range,"
    "train/entropy_loss,train/explained_variance,train/learning_rate,train/loss,"
    "train/n_updates,train/policy_gradient_loss,train/std,train/value_loss";

int train(int argc, char** argv) {
  examples::Cli cli(argc, argv, "odm train: train a policy with PPO on a body\n  --body (default reacher2): " +
                                    known_bodies());
  const std::string body_flag = cli.text("body", "");  // empty: reacher2, unless --unimal
  const std::string unimal = cli.text("unimal", "");    // a Unimal MJCF file instead of --body
  if (!unimal.empty() && !body_flag.empty())
    throw std::invalid_argument("give --body or --unimal, not both");
  const std::string body_name =
      !unimal.empty() ? kUnimalPrefix + unimal : body_flag.empty() ? "reacher2" : body_flag;
  const std::string default_out =
      "runs/" + (unimal.empty() ? body_name : "unimal-" + std::filesystem::path(unimal).stem().string());
  const std::string algo = cli.text("algo", "ppo");
  const long steps = cli.integer("steps", 200'000, 1, 10'000'000'000L);
  const long seed = cli.integer("seed", 0, 0, 1L << 62);
  const long copies = cli.integer("envs", 8, 1, 4096);
  const long threads = cli.integer("threads", 2, 1, 256);
  const std::string preset = cli.text("preset", "sb3");
  const std::string config_file = cli.text("config", "");
  const std::string out_dir = cli.text("out", default_out);
  const long every = cli.integer("checkpoint-every", 100'000, 1, 10'000'000'000L);
  const std::string resume = cli.text("resume", "");
  const long keep = cli.integer("keep-checkpoints", 0, 0, 1);  // 1: also checkpoint-<steps>.safetensors
  // For testing the fault path: after this iteration, a parameter is set to NaN (0: never).
  const long inject_nan = cli.integer("debug-inject-nan", 0, 0, 1L << 40);
  if (!cli.finish()) return 0;
  if (algo != "ppo")
    throw std::invalid_argument("--algo: '" + algo + "' cannot be trained here (known: ppo; "
                                "'random' has nothing to train, use odm eval --algo random)");
  rl::PpoConfig config = rl::ppo_preset(preset);
  if (!config_file.empty()) config = examples::config_from_file(config_file, config);

  io::Metadata resumed;
  if (!resume.empty()) {  // the checkpoint's settings win: a resumed run is the same run
    if (!std::filesystem::exists(resume)) throw std::invalid_argument("--resume: no file '" + resume + "'");
    resumed = read_metadata(resume);
    if (need(resumed, "odm.body", resume) != body_name)
      throw std::invalid_argument("--resume: " + resume + " is a run of body '" + resumed["odm.body"] +
                                  "', not '" + body_name + "'");
    const std::string name = need(resumed, "odm.preset", resume);
    config = examples::config_from_text(need(resumed, "odm.config", resume), resume, {});
    config.preset_name = name;
  }
  return with_body(body_name, [&]<class E>(const Body<E>& body) -> int {
    Envs<E> envs(body, copies, int(threads), config);  // first: a bad body fails before files appear
    std::filesystem::create_directories(out_dir);
    const std::filesystem::path dir(out_dir), ckpt = dir / "checkpoint.safetensors";

    Policy policy(envs.raw.morphology());
    std::mt19937_64 init{std::uint64_t(seed)};
    policy.reset(init);
    auto run = [&](auto& venv) {
      using Venv = std::remove_cvref_t<decltype(venv)>;
      rl::Ppo ppo(venv, policy, config, std::uint64_t(seed));
      auto run_state = [&] {
        std::string text;  // stays empty where the environment cannot be snapshot
        if constexpr (env::SnapshottableVector<Venv>) {
          io::StateWriter w;
          ppo.save_state(w);
          venv.save_snapshot(w);
          text = w.text();
        }
        return text;
      };
      std::ofstream csv;
      std::vector<double> xs, ys;  // the learning curve: (steps, ep_rew_mean)
      if (!resume.empty()) {
        io::load_checkpoint<float>(resume, policy, ppo.optimizer());
        envs.obs.load_state(normaliser_state(resumed, "odm.obs_norm"));
        envs.reward.load_state(normaliser_state(resumed, "odm.reward_norm"));
        const auto state = resumed.find("odm.run_state");
        bool exact = false;
        if constexpr (env::SnapshottableVector<Venv>) {
          if (state != resumed.end()) {
            auto r = io::StateReader::from_text(state->second, "--resume " + resume + ": odm.run_state");
            ppo.load_state(r, /*environment_restored=*/true);
            venv.load_snapshot(r);
            r.finish();
            exact = true;
          }
        }
        if (!exact) {  // an older checkpoint: counters only, episodes in flight start again
          ppo.resume_at(std::stol(need(resumed, "odm.iteration", resume)),
                        std::stol(need(resumed, "odm.timesteps", resume)),
                        std::stol(need(resumed, "odm.n_updates", resume)));
          std::istringstream(need(resumed, "odm.rng", resume)) >> ppo.rng();
        }
        continue_log(dir / "progress.csv", kColumns, ppo.iteration(), xs, ys);
        csv.open(dir / "progress.csv", std::ios::app);
        std::printf("resumed %s at step %ld (%s)\n", resume.c_str(), ppo.timesteps(),
                    exact ? "run state restored: continues exactly"
                          : "no run state in it: environments restart, not bit-exact");
      } else {
        csv.open(dir / "progress.csv");
        csv << kColumns << "\n";
      }
      std::printf("odm train: body %s, %ld copies, preset '%s', seed %ld, %ld steps -> %s\n",
                  body_name.c_str(), copies, config.preset_name.c_str(), seed, steps, out_dir.c_str());
      std::signal(SIGINT, on_interrupt);
      const long first = ppo.timesteps();  // 0, or where a resumed run stood
      io::Progress progress(std::max(steps - first, 1L), "train", 1.0);
      long next_checkpoint = (ppo.timesteps() / every + 1) * every;
      bool interrupted = false;
      double rollout_seconds = 0, update_seconds = 0;
      try {
        ppo.learn(steps, [&](const rl::IterationStats& s) {
          progress.update(std::min(s.total_timesteps, steps) - first, {{"ep_rew_mean", s.ep_rew_mean}, {"ep_len", s.ep_len_mean}});
          csv << s.iteration << ',' << s.total_timesteps << ',' << s.fps << ',' << s.time_elapsed << ','
              << s.ep_rew_mean << ',' << s.ep_len_mean << ',' << s.approx_kl << ',' << s.clip_fraction
              << ',' << s.clip_range << ',' << s.entropy_loss << ',' << s.explained_variance << ','
              << s.learning_rate << ',' << s.loss << ',' << s.n_updates << ','
              << s.policy_gradient_loss << ',' << s.std << ',' << s.value_loss << '\n';
          csv.flush();
          rollout_seconds += s.rollout_seconds, update_seconds += s.update_seconds;
          if (std::isfinite(s.ep_rew_mean)) xs.push_back(double(s.total_timesteps)), ys.push_back(s.ep_rew_mean);
          if (s.total_timesteps >= next_checkpoint) {
            const std::string state = run_state();
            save(ckpt, policy, ppo, envs, body_name, std::uint64_t(seed), state);
            if (keep)
              save(dir / ("checkpoint-" + std::to_string(s.total_timesteps) + ".safetensors"), policy,
                   ppo, envs, body_name, std::uint64_t(seed), state);
            next_checkpoint = (s.total_timesteps / every + 1) * every;
          }
          if (inject_nan > 0 && s.iteration == inject_nan) {
            std::fprintf(stderr, "odm train: --debug-inject-nan: parameter '%s' set to NaN after iteration %ld\n",
                         ppo.optimizer().params()[0].name.c_str(), s.iteration);
            ppo.optimizer().params()[0].slot->value[0] = std::numeric_limits<float>::quiet_NaN();
          }
          if (g_interrupted) interrupted = true;
          return !interrupted;
        });
      } catch (const std::exception& e) {  // a fault: keep the last good checkpoint untouched
        std::fprintf(stderr, "odm train: stopped: %s\nthe last good checkpoint is %s\n", e.what(),
                     std::filesystem::exists(ckpt) ? ckpt.c_str() : "(none yet)");
        return 1;
      }
      save(ckpt, policy, ppo, envs, body_name, std::uint64_t(seed), run_state());
      io::SvgPlot plot("PPO on " + body_name + " (preset " + config.preset_name + ")", "steps",
                       "mean episode return (last 100)");
      plot.add("ep_rew_mean", xs, ys);
      plot.save((dir / "learning_curve.svg").string());
      std::printf("%s at step %ld: ep_rew_mean %.3f; wrote %s, progress.csv, learning_curve.svg\n",
                  interrupted ? "interrupted" : "done", ppo.timesteps(), ppo.stats().ep_rew_mean,
                  ckpt.c_str());
      std::printf("time: rollouts %.2f s, updates %.2f s\n", rollout_seconds, update_seconds);
      return interrupted ? 130 : 0;
    };
    if (config.normalize_observations && config.normalize_rewards) return run(envs.reward);
    if (config.normalize_observations) return run(envs.obs);
    if (config.normalize_rewards)
      throw std::invalid_argument("reward normalisation without observation normalisation is not "
                                  "offered by this trainer; set both or neither");
    return run(envs.raw);
  });
}

int evaluate(int argc, char** argv) {
  examples::Cli cli(argc, argv, "odm eval: run a trained policy (or the Random baseline) for N episodes");
  const std::string checkpoint = cli.text("checkpoint", "");
  const std::string algo = cli.text("algo", "ppo");
  const std::string body_flag = cli.text("body", "");
  const std::string unimal = cli.text("unimal", "");  // a Unimal MJCF file instead of --body
  if (!unimal.empty() && !body_flag.empty())
    throw std::invalid_argument("give --body or --unimal, not both");
  std::string body_name = unimal.empty() ? body_flag : kUnimalPrefix + unimal;
  const long episodes = cli.integer("episodes", 20, 1, 1'000'000);
  const long seed = cli.integer("seed", 12345, 0, 1L << 62);
  const long copies = cli.integer("envs", 4, 1, 4096);
  const long stochastic = cli.integer("stochastic", 0, 0, 1);
  if (!cli.finish()) return 0;
  rl::EvaluationResult r;
  if (algo == "random") {
    if (body_name.empty()) throw std::invalid_argument("--algo random needs --body");
    with_body(body_name, [&]<class E>(const Body<E>& body) {
      Envs<E> envs(body, copies, 2, rl::PpoConfig::sb3());
      rl::RandomPolicy random(envs.raw.morphology());
      r = rl::evaluate(envs.raw, random, episodes, std::uint64_t(seed), false);
      return 0;
    });
  } else if (algo == "ppo") {
    if (checkpoint.empty()) throw std::invalid_argument("--checkpoint: needed to evaluate a PPO policy");
    if (!std::filesystem::exists(checkpoint))
      throw std::invalid_argument("--checkpoint: no file '" + checkpoint + "'");
    const io::Metadata meta = read_metadata(checkpoint);
    const std::string trained = need(meta, "odm.body", checkpoint);
    if (!body_name.empty() && body_name != trained)
      throw std::invalid_argument("--body: the checkpoint was trained on '" + trained + "', not '" +
                                  body_name + "'");
    body_name = trained;
    const rl::PpoConfig config = examples::config_from_text(need(meta, "odm.config", checkpoint), checkpoint, {});
    with_body(body_name, [&]<class E>(const Body<E>& body) {
      Envs<E> envs(body, copies, 2, config);
      Policy policy(envs.raw.morphology());
      io::load_checkpoint<float>(checkpoint, policy, io::LoadOptions{.allow_extra = true});
      rl::GaussianActor<Policy> actor(policy, copies);
      if (config.normalize_observations) {
        envs.obs.load_state(normaliser_state(meta, "odm.obs_norm"));
        envs.obs.set_training(false);
        r = rl::evaluate(envs.obs, actor, episodes, std::uint64_t(seed), stochastic == 0);
      } else {
        r = rl::evaluate(envs.raw, actor, episodes, std::uint64_t(seed), stochastic == 0);
      }
      return 0;
    });
  } else {
    throw std::invalid_argument("--algo: unknown algorithm '" + algo + "' (known: ppo, random)");
  }
  std::printf("%s on %s, %ld episodes (%s): return %.3f +- %.3f, length %.1f +- %.1f\n", algo.c_str(),
              body_name.c_str(), episodes, algo == "random" ? "uniform actions"
                                           : stochastic ? "stochastic" : "deterministic",
              r.mean_return, r.std_return, r.mean_length, r.std_length);
  return 0;
}

void usage() {
  std::printf(
      "odm: train and evaluate policies on odm's bodies\n\n"
      "usage: odm <command> [--flag value ...]\n"
      "  train   train with PPO (odm train --help)\n"
      "  eval    evaluate a checkpoint or the Random baseline (odm eval --help)\n");
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2 || std::string(argv[1]) == "--help" || std::string(argv[1]) == "-h") {
    usage();
    return argc < 2 ? 2 : 0;
  }
  const std::string command = argv[1];
  try {
    if (command == "train") return train(argc - 1, argv + 1);
    if (command == "eval") return evaluate(argc - 1, argv + 1);
    std::fprintf(stderr, "odm: unknown command '%s' (known: train, eval)\n", command.c_str());
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "odm %s: %s\n", command.c_str(), e.what());
    return 2;
  }
}
