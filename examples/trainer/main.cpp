// odm: the example trainer, and the model of how a program composes odm's parts.
//
//   odm train --body hopper --config scripts/results/hopper.cfg --steps 1000000 --envs 2 --out runs/h
//   odm train ... --resume runs/h/checkpoint.safetensors       (continue a run, bit for bit)
//   odm eval  --checkpoint runs/h/checkpoint.safetensors --episodes 100 [--stochastic 1]
//   odm eval  --body hopper --algo random --episodes 100        (the Random baseline)
//
// A run is: a body (examples/common/bodies.hpp) in a normalised vector environment, an MLP
// actor-critic, rl::Ppo, and the run machinery of include/odm/run: the run directory (locked),
// the progress log (SB3's columns), checkpoints with the whole run state (exact resume,
// docs/design/0038), and the stop signal (SIGINT, SIGTERM and SIGHUP save a checkpoint and exit).
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <limits>
#include <optional>
#include <sstream>
#include <string>

#include "../common/bodies.hpp"
#include "../common/cli.hpp"
#include "../common/config_text.hpp"
#include "eval_command.hpp"
#include "odm/io/progress.hpp"
#include "odm/io/svg_plot.hpp"
#include "odm/rl/mlp_actor_critic.hpp"
#include "odm/rl/ppo.hpp"
#include "odm/rl/ppo_columns.hpp"
#include "odm/run/run_checkpoint.hpp"
#include "odm/run/run_directory.hpp"
#include "odm/run/stop_signal.hpp"

namespace {

using namespace odm;
using examples::Policy;

// What a checkpoint records besides tensors and the run state.
template <class Ppo, class Envs>
io::Metadata run_metadata(Ppo& ppo, const Envs& envs, const std::string& body, long seed) {
  std::ostringstream rng;  // for resuming on counters alone, where the run state cannot be kept
  rng << ppo.rng();
  io::Metadata m = {{"odm.body", body},
                    {"odm.algo", "ppo"},
                    {"odm.preset", ppo.config().preset_name},
                    {"odm.config", examples::config_to_text(ppo.config())},
                    {"odm.seed", std::to_string(seed)},
                    {"odm.iteration", std::to_string(ppo.iteration())},
                    {"odm.timesteps", std::to_string(ppo.timesteps())},
                    {"odm.n_updates", std::to_string(ppo.stats().n_updates)},
                    {"odm.rng", rng.str()}};
  m.merge(run::normaliser_entries("odm.obs_norm", envs.obs.state()));
  m.merge(run::normaliser_entries("odm.reward_norm", envs.reward.state()));
  return m;
}

int train(int argc, char** argv) {
  examples::Cli cli(argc, argv, "odm train: train a policy with PPO on a body\n  bodies: " +
                                    examples::known_bodies());
  const std::string body = examples::body_name(cli.text("body", ""), cli.text("unimal", ""));
  const std::string algo = cli.text("algo", "ppo");
  const long steps = cli.integer("steps", 200'000, 1, 10'000'000'000L);
  long seed = cli.integer("seed", 0, 0, 1L << 62);
  const long copies = cli.integer("envs", 8, 1, 4096);
  const long threads = cli.integer("threads", 2, 1, 256);
  const std::string preset = cli.text("preset", "sb3");
  const std::string config_file = cli.text("config", "");
  const std::string out = cli.text("out", "runs/" + (body.starts_with(examples::kUnimalPrefix)
      ? "unimal-" + std::filesystem::path(body.substr(std::strlen(examples::kUnimalPrefix))).stem().string() : body));
  const long every = cli.integer("checkpoint-every", 100'000, 1, 10'000'000'000L);
  const std::string resume = cli.text("resume", "");
  const long keep = cli.integer("keep-checkpoints", 0, 0, 1);  // 1: also checkpoint-<steps>
  const long inject_nan = cli.integer("debug-inject-nan", 0, 0, 1L << 40);  // tests the fault path
  if (!cli.finish()) return 0;
  if (algo != "ppo")
    throw std::invalid_argument("--algo: '" + algo + "' cannot be trained here (known: ppo; "
                                "'random' has nothing to train, use odm eval --algo random)");
  rl::PpoConfig config = rl::ppo_preset(preset);
  if (!config_file.empty()) config = examples::config_from_file(config_file, config);

  std::optional<run::RunMetadata> resumed;
  if (!resume.empty()) {  // a resumed run is the same run: its checkpoint's settings hold
    if (const std::string why = io::unreadable_reason(resume); !why.empty())
      throw std::invalid_argument("--resume: " + why);
    resumed = run::RunMetadata::read(resume);
    if (resumed->text("odm.body") != body)
      throw std::invalid_argument("--resume: " + resume + " is a run of body '" +
                                  printable(resumed->text("odm.body")) + "', not '" + body + "'");
    const long saved_seed = resumed->integer("odm.seed", 0, 1L << 62);
    if (cli.given("seed") && seed != saved_seed)
      throw std::invalid_argument("--seed " + std::to_string(seed) + " contradicts the run's seed " +
                                  std::to_string(saved_seed) + " in " + resume + "; drop --seed to resume");
    seed = saved_seed;
    rl::PpoConfig saved = examples::config_from_text(resumed->text("odm.config"), resume, {});
    saved.preset_name = resumed->text("odm.preset");
    if (cli.given("config") || cli.given("preset"))
      if (const std::string d = examples::first_difference(config, saved); !d.empty())
        throw std::invalid_argument("--config/--preset: " + d + " in " + resume +
                                    "; drop them to resume with the run's own settings");
    config = saved;
  }
  return examples::with_body(body, [&]<class E>(const examples::Body<E>& b) -> int {
    examples::NormalizedEnvs<E> envs(b, copies, int(threads), config.gamma, config.normalization_clip);
    run::RunDirectory dir(out);  // after the body: a bad body fails before files appear
    for (const auto& f : dir.removed_temporaries()) std::printf("removed a stale %s\n", f.c_str());
    const std::string ckpt = dir.file("checkpoint.safetensors");
    Policy policy(envs.raw.morphology());
    std::mt19937_64 init{std::uint64_t(seed)};
    policy.reset(init);

    auto run = [&](auto& venv) -> int {
      rl::Ppo ppo(venv, policy, config, std::uint64_t(seed));
      run::ProgressLog<rl::IterationStats> log(dir.file("progress.csv"), rl::ppo_columns());
      auto save = [&](const std::string& path) {
        io::Metadata meta = run_metadata(ppo, envs, body, seed);
        if (std::string state = run::save_run_state(ppo, venv); !state.empty())
          meta.emplace(run::kRunStateKey, std::move(state));
        io::save_checkpoint<float>(path, policy, ppo.optimizer(), meta);
      };
      if (resumed) {
        io::load_checkpoint<float>(resume, policy, ppo.optimizer());
        envs.obs.load_state(resumed->normaliser("odm.obs_norm", envs.raw.morphology().flat_obs_size()));
        envs.reward.load_state(resumed->normaliser("odm.reward_norm", 1));
        const bool exact = run::restore_run_state(*resumed, ppo, venv);
        if (!exact) {  // an older checkpoint: counters only, episodes in flight start again
          ppo.resume_at(resumed->integer("odm.iteration", 0, run::kMaxCount),
                        resumed->integer("odm.timesteps", 0, run::kMaxCount),
                        resumed->integer("odm.n_updates", 0, run::kMaxCount));
          resumed->engine("odm.rng", ppo.rng());
        }
        log.resume(double(ppo.iteration()));
        std::printf("resumed %s at step %ld (%s)\n", resume.c_str(), ppo.timesteps(),
                    exact ? "run state restored: continues exactly"
                          : "no run state in it: environments restart, not bit-exact");
      } else {
        log.start();
      }
      std::printf("odm train: body %s, %ld copies, preset '%s', seed %ld, %ld steps -> %s\n",
                  body.c_str(), copies, config.preset_name.c_str(), seed, steps, out.c_str());
      run::StopSignal stop;  // SIGINT, SIGTERM, SIGHUP: finish the iteration, save, exit
      const long first = ppo.timesteps();
      io::Progress progress(std::max(steps - first, 1L), "train", 1.0);
      long next_checkpoint = (first / every + 1) * every;
      double rollout_seconds = 0, update_seconds = 0;
      try {
        ppo.learn(steps, [&](const rl::IterationStats& s) {
          progress.update(std::min(s.total_timesteps, steps) - first,
                          {{"ep_rew_mean", s.ep_rew_mean}, {"ep_len", s.ep_len_mean}});
          log.append(s);
          rollout_seconds += s.rollout_seconds, update_seconds += s.update_seconds;
          if (s.total_timesteps >= next_checkpoint) {
            log.sync();
            save(ckpt);
            if (keep) save(dir.file("checkpoint-" + std::to_string(s.total_timesteps) + ".safetensors"));
            next_checkpoint = (s.total_timesteps / every + 1) * every;
          }
          if (inject_nan > 0 && s.iteration == inject_nan) {
            auto& p = ppo.optimizer().params()[0];
            std::fprintf(stderr, "odm train: --debug-inject-nan: parameter '%s' set to NaN after "
                                 "iteration %ld\n", p.name.c_str(), s.iteration);
            p.slot->value[0] = std::numeric_limits<float>::quiet_NaN();
          }
          return !stop.requested();
        });
        save(ckpt);
        std::vector<double> xs, ys;  // the learning curve: (steps, ep_rew_mean) where defined
        const auto at = log.column("time/total_timesteps"), ret = log.column("rollout/ep_rew_mean");
        for (std::size_t i = 0; i < at.size(); ++i)
          if (std::isfinite(ret[i])) xs.push_back(at[i]), ys.push_back(ret[i]);
        io::SvgPlot plot("PPO on " + body + " (preset " + config.preset_name + ")", "steps",
                         "mean episode return (last 100)");
        plot.add("ep_rew_mean", xs, ys);
        plot.save(dir.file("learning_curve.svg"));
      } catch (const std::exception& e) {  // a fault: the last good checkpoint stays as it was
        std::fprintf(stderr, "odm train: stopped: %s\nthe last good checkpoint is %s\n", e.what(),
                     std::filesystem::exists(ckpt) ? ckpt.c_str() : "(none yet)");
        return 1;
      }
      if (stop.requested()) std::printf("stopped by %s: ", stop.name());
      std::printf("%s at step %ld: ep_rew_mean %.3f; wrote %s, progress.csv, learning_curve.svg\n",
                  stop.requested() ? "interrupted" : "done", ppo.timesteps(), ppo.stats().ep_rew_mean,
                  ckpt.c_str());
      std::printf("time: rollouts %.2f s, updates %.2f s\n", rollout_seconds, update_seconds);
      return stop.requested() ? 128 + stop.signal() : 0;
    };
    if (config.normalize_observations && config.normalize_rewards) return run(envs.reward);
    if (config.normalize_observations) return run(envs.obs);
    if (config.normalize_rewards)
      throw std::invalid_argument("reward normalisation without observation normalisation is not "
                                  "offered by this trainer; set both or neither");
    return run(envs.raw);
  });
}

}  // namespace

int main(int argc, char** argv) {
  const std::string command = argc < 2 ? "" : argv[1];
  if (command.empty() || command == "--help" || command == "-h") {
    std::printf("odm: train and evaluate policies on odm's bodies\n\n"
                "usage: odm <command> [--flag value ...]\n"
                "  train   train with PPO (odm train --help)\n"
                "  eval    evaluate a checkpoint or the Random baseline (odm eval --help)\n");
    return command.empty() ? 2 : 0;
  }
  try {
    if (command == "train") return train(argc - 1, argv + 1);
    if (command == "eval") return examples::evaluate(argc - 1, argv + 1);
    std::fprintf(stderr, "odm: unknown command '%s' (known: train, eval)\n", printable(command).c_str());
    return 2;
  } catch (const IoError& e) {  // the machine failed (a full disk, a file-size limit): status 1
    std::fprintf(stderr, "odm %s: %s\n", command.c_str(), e.what());
    return 1;
  } catch (const std::exception& e) {  // the input is wrong: status 2
    std::fprintf(stderr, "odm %s: %s\n", command.c_str(), e.what());
    return 2;
  }
}
