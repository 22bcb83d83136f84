// odm: the example trainer, and the model of how a program composes odm's parts.
//
//   odm train --body hopper                 (the body's shipped settings: the results table's recipe)
//   odm train --body hopper --list-settings (every value in effect and where it came from)
//   odm train ... --resume runs/hopper/checkpoint.safetensors   (continue a run, bit for bit)
//   odm eval  --checkpoint runs/hopper/checkpoint.safetensors --episodes 100 [--stochastic] [--json]
//   odm eval  --body hopper --algo random --episodes 100        (the Random baseline)
//   odm train --algo dt --dataset data/hopper/medium.hdf5        (the Decision Transformer, offline)
//   odm eval  --algo dt --checkpoint runs/dt-.../checkpoint.safetensors --target-return 3600
//   odm render --checkpoint runs/hopper/checkpoint.safetensors   (key frames and an mp4)
//
// A run is: settings resolved from one table (examples/common/settings.hpp: defaults, the body's
// settings file, --config, flags; docs/design/0050), a body (examples/common/bodies.hpp) in a
// normalised vector environment, an MLP actor-critic of the configured shape, rl::Ppo, optional
// deterministic evaluation on separate copies (docs/design/0052), and the run machinery of
// include/odm/run: the run directory (locked, refused when it holds another run), the progress
// log (SB3's columns plus eval/), per-episode logs, checkpoints with the whole run state (exact
// resume, docs/design/0038), and the stop signal (SIGINT, SIGTERM and SIGHUP save and exit).
// Under `mpirun -np N` (odm::mpi, docs/design/0064) each rank steps envs / N copies and PPO averages
// gradients over the ranks; rank 0 alone writes the run directory, and a checkpoint holds every
// rank's run state.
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
#include "../common/settings.hpp"
#include "body_settings.hpp"
#include "collect_command.hpp"
#include "dt_command.hpp"
#include "command_line.hpp"
#include "eval_command.hpp"
#include "finetune_command.hpp"
#include "generate_command.hpp"
#include "job.hpp"
#include "metamorph_command.hpp"
#include "ppo_run_logs.hpp"
#include "pretrain_command.hpp"
#include "render_command.hpp"
#include "odm/io/progress.hpp"
#include "odm/io/svg_plot.hpp"
#include "odm/rl/mlp_actor_critic.hpp"
#include "odm/rl/ppo.hpp"
#include "odm/rl/evaluate.hpp"
#include "odm/rl/gaussian_actor.hpp"
#include "odm/rl/ppo_columns.hpp"
#include "odm/run/run_checkpoint.hpp"
#include "odm/run/run_directory.hpp"
#include "odm/run/stop_signal.hpp"

#if defined(__SANITIZE_ADDRESS__) && defined(ODM_EXAMPLES_RENDER)
// LeakSanitizer: Mesa's software OpenGL (libOSMesa) keeps a few hundred bytes of its own past
// OSMesaDestroyContext (stacks end in libOSMesa, no odm frame); only those are suppressed.
extern "C" const char* __lsan_default_suppressions() { return "leak:libOSMesa.so\n"; }
#endif

namespace {

using namespace odm;
using examples::Policy;

// What a checkpoint records besides tensors and the run state.
template <class Ppo, class Envs>
io::Metadata run_metadata(Ppo& ppo, const Envs& envs, const std::string& body,
                          const examples::TrainSettings& s, const std::string& label) {
  std::ostringstream rng;  // for resuming on counters alone, where the run state cannot be kept
  rng << ppo.rng();
  io::Metadata m = {{"odm.body", body},
                    {"odm.algo", "ppo"},
                    {"odm.preset", label},
                    {"odm.config", examples::stored_text(s, label)},
                    {"odm.seed", std::to_string(s.seed)},
                    {"odm.iteration", std::to_string(ppo.iteration())},
                    {"odm.timesteps", std::to_string(ppo.timesteps())},
                    {"odm.n_updates", std::to_string(ppo.stats().n_updates)},
                    {"odm.rng", rng.str()}};
  m.merge(run::normaliser_entries("odm.obs_norm", envs.obs.state()));
  m.merge(run::normaliser_entries("odm.reward_norm", envs.reward.state()));
  return m;
}

using Row = examples::PpoRow;
using examples::EpisodeRow;
using examples::episode_columns;

// The settings of a run, lowest first: preset, body file, --config, flags (docs/design/0050).
struct Resolved {
  examples::Settings settings;
  std::string label;  // "sb3 + <body file>": the preset name results and checkpoints carry
  std::vector<std::string> notes;
};

Resolved resolve_settings(const examples::TrainCommandLine& cl, const std::string& body) {
  Resolved r;
  std::optional<examples::SettingsLayer> config;
  if (cl.flags.count("config")) {
    const std::string path = cl.flags.at("config");
    config = examples::read_settings_file(path, "config " + path, "--config");
  }
  std::string preset = cl.flag("preset", "");
  if (!preset.empty()) rl::ppo_preset(preset);  // named if unknown
  if (config && !config->preset.empty()) {
    if (!preset.empty() && preset != config->preset)
      throw std::invalid_argument("--preset " + preset + " contradicts 'preset = " + config->preset +
                                  "' in " + cl.flags.at("config"));
    preset = config->preset;
  }
  if (preset.empty()) preset = "sb3";
  r.settings.reset(preset);
  r.label = preset;
  const std::string dir = examples::body_settings_dir();
  const std::string file = examples::body_settings_file(body);
  if (!cl.flag_switch("body_settings", true)) {
    r.notes.push_back("body settings: not applied (--body-settings false)");
  } else if (file.empty()) {
    r.notes.push_back("body settings: none shipped for '" + body + "'" +
                      (dir.empty() ? " (no settings folder found; set ODM_SETTINGS_DIR)" : " in " + dir));
  } else if (preset != "sb3") {
    r.notes.push_back("body settings: " + file + " not applied: it tunes preset sb3, this run uses '" +
                      preset + "'");
  } else {
    r.settings.apply(examples::read_settings_file(file, "body file " + file, "body settings"));
    r.label += " + " + file;
  }
  if (config) {
    r.settings.apply(*config);
    if (!config->entries.empty()) r.label += " + " + cl.flags.at("config");
  }
  r.settings.apply(cl.settings);
  for (const auto& e : cl.settings.entries)  // the label names what changed the training settings
    if (e.setting->scope == examples::Scope::stored) {
      r.label += " + flags";
      break;
    }
  r.settings.values().ppo.preset_name = r.label;
  r.settings.values().ppo.validate();
  return r;
}

int train(int argc, char** argv, examples::Job& job) {
  dist::Communicator& comm = job.comm();
  const int ranks = comm.size();
  const bool root = comm.is_root();
  if (!root && std::freopen("/dev/null", "w", stdout) == nullptr)  // rank 0 alone prints and writes
    throw IoError("cannot silence rank " + std::to_string(comm.rank()) + "'s output");
  const examples::TrainCommandLine cl = examples::parse_train_command_line(argc, argv);
  if (cl.help) {
    std::fputs(examples::train_help(examples::known_bodies()).c_str(), stdout);
    return 0;
  }
  if (cl.flag_switch("help_markdown", false)) {
    std::fputs(examples::train_reference_markdown().c_str(), stdout);
    return 0;
  }
  if (cl.flag("algo", "ppo") == "metamorph" ||
      (cl.flags.count("resume") && examples::is_metamorph_checkpoint(cl.flags.at("resume"))))
    return examples::train_metamorph(argc, argv, comm);
  const std::string body =
      examples::body_name(cl.flag("body", ""), cl.flag("unimal", ""), cl.flag("task", "flat"));
  const std::string algo = cl.flag("algo", "ppo");
  if (algo != "ppo")
    throw std::invalid_argument("--algo: '" + algo + "' cannot be trained here (known: ppo, metamorph, dt; "
                                "'random' has nothing to train, use odm eval --algo random)");
  const std::string resume = cl.flag("resume", "");
  Resolved resolved = resolve_settings(cl, body);
  examples::Settings& settings = resolved.settings;

  if (ranks > 1 && !cl.given("shards") && settings.values().ppo.shards == 1) {
    settings.values().ppo.shards = ranks;  // one shard per rank unless asked otherwise
    settings.set_source("shards", "mpirun -np " + std::to_string(ranks));
    settings.values().ppo.validate();
  }

  std::optional<run::RunMetadata> resumed;
  if (!resume.empty()) {  // a resumed run is the same run: its checkpoint's settings hold
    if (const std::string why = io::unreadable_reason(resume); !why.empty())
      throw std::invalid_argument("--resume: " + why);
    resumed = run::RunMetadata::read(resume);
    examples::refuse_other_rank_count(*resumed, resume, ranks);
    if (resumed->text("odm.body") != body)
      throw std::invalid_argument("--resume: " + resume + " is a run of body '" +
                                  printable(resumed->text("odm.body")) + "', not '" + body + "'");
    const long saved_seed = resumed->integer("odm.seed", 0, 1L << 62);
    if (cl.given("seed") && settings.values().seed != saved_seed)
      throw std::invalid_argument("--seed " + std::to_string(settings.values().seed) +
                                  " contradicts the run's seed " + std::to_string(saved_seed) + " in " +
                                  resume + "; drop --seed to resume");
    examples::TrainSettings saved = examples::settings_from_stored(resumed->text("odm.config"), resume);
    bool stored_given = cl.given("config") || cl.given("preset");
    for (const auto& e : cl.settings.entries) stored_given |= e.setting->scope == examples::Scope::stored;
    if (stored_given)
      if (const std::string d = examples::first_difference(settings.values(), saved); !d.empty())
        throw std::invalid_argument("--config/--preset: " + d + " in " + resume +
                                    "; drop them to resume with the run's own settings");
    resolved.label = resumed->text("odm.preset");
    saved.ppo.preset_name = resolved.label;
    settings.replace_stored(saved, "checkpoint " + resume);
    settings.values().seed = saved_seed;
    settings.set_source("seed", "checkpoint " + resume);
  }
  if (cl.flag_switch("list_settings", false)) {
    for (const auto& n : resolved.notes) std::printf("# %s\n", n.c_str());
    std::fputs(settings.provenance_text().c_str(), stdout);
    return 0;
  }
  const examples::TrainSettings& s = settings.values();
  const rl::PpoConfig& config = s.ppo;
  const std::string out = cl.flag("out", "runs/" + examples::body_label(body));
  const bool overwrite = cl.flag_switch("overwrite", false);
  const long inject_nan = std::stol(cl.flag("debug_inject_nan", "0"));  // tests the fault path

  if (s.envs % ranks != 0)
    throw std::invalid_argument("--envs " + std::to_string(s.envs) + " does not split over " +
                                std::to_string(ranks) + " ranks (each rank steps envs / ranks copies)");

  return examples::with_body(body, [&]<class E>(const examples::Body<E>& b) -> int {
    examples::NormalizedEnvs<E> envs(b, s.envs / ranks, int(s.threads), config.gamma, config.normalization_clip);
    if (ranks > 1) envs.obs.set_communicator(&comm), envs.reward.set_communicator(&comm);
    // After the body: a bad body fails before files appear.
    const examples::RankRunFolder dir(out, root, resumed.has_value(), overwrite);
    const std::string ckpt = dir.file("checkpoint.safetensors");
    Policy policy(envs.raw.morphology(), s.policy);
    std::mt19937_64 init{std::uint64_t(s.seed)};
    policy.reset(init);

    auto run = [&](auto& venv) -> int {
      rl::Ppo ppo(venv, policy, config, std::uint64_t(s.seed), comm);
      run::ProgressLog<Row> log(dir.file("progress.csv"), examples::ppo_row_columns());
      run::ProgressLog<EpisodeRow> episodes(dir.file("episodes.csv"), episode_columns("copy"));
      run::ProgressLog<EpisodeRow> evaluations(dir.file("evaluations.csv"), episode_columns("episode"));
      auto save = [&](const std::string& path) {  // every rank calls it: it gathers their states
        const std::vector<std::string> states = comm.gather(run::save_run_state(ppo, venv));
        if (!root) return;
        io::Metadata meta = run_metadata(ppo, envs, body, s, resolved.label);
        for (int r = 0; r < ranks; ++r)
          if (!states[std::size_t(r)].empty()) meta.emplace(run::run_state_key(r), states[std::size_t(r)]);
        if (ranks > 1) meta.emplace("odm.ranks", std::to_string(ranks));
        io::save_checkpoint<float>(path, policy, ppo.optimizer(), meta);
      };
      if (resumed) {
        io::load_checkpoint<float>(resume, policy, ppo.optimizer());
        envs.obs.load_state(resumed->normaliser("odm.obs_norm", envs.raw.morphology().flat_obs_size()));
        envs.reward.load_state(resumed->normaliser("odm.reward_norm", 1));
        const bool exact = run::restore_run_state(*resumed, ppo, venv, run::run_state_key(comm.rank()));
        if (!exact) {  // an older checkpoint: counters only, episodes in flight start again
          ppo.resume_at(resumed->integer("odm.iteration", 0, run::kMaxCount),
                        resumed->integer("odm.timesteps", 0, run::kMaxCount),
                        resumed->integer("odm.n_updates", 0, run::kMaxCount));
          resumed->engine("odm.rng", ppo.rng());
        }
        if (root) {
          log.resume(double(ppo.iteration()));
          episodes.resume(double(ppo.iteration()));
          evaluations.resume(double(ppo.iteration()));
        }
        std::printf("resumed %s at step %ld (%s)\n", resume.c_str(), ppo.timesteps(),
                    exact ? "run state restored: continues exactly"
                          : "no run state in it: environments restart, not bit-exact");
      } else if (root) {
        log.start();
        episodes.start();
        evaluations.start();
      }
      const long first = ppo.timesteps();
      const long per = s.envs * long(config.steps_per_env);
      const long iterations = s.steps > first ? (s.steps - first + per - 1) / per : 0;
      const long last = first + iterations * per;  // the first iteration boundary at or past --steps
      std::printf("odm train: body %s, %ld copies, preset '%s', seed %ld -> %s\n", body.c_str(), s.envs,
                  resolved.label.c_str(), s.seed, out.c_str());
      if (ranks > 1)
        std::printf("data parallel: %d ranks x %ld copies, %d shards, %zu bytes per gradient collective\n", ranks,
                    s.envs / ranks, config.shards, ppo.allreduce_bytes());
      for (const auto& n : resolved.notes) std::printf("%s\n", n.c_str());
      const std::string provenance = settings.provenance_text();
      std::printf("%s", provenance.c_str());
      if (root) io::write_file_atomically(dir.file("settings.txt"), provenance);
      std::printf("budget: --steps %ld -> %ld steps: %ld iterations of %ld (%ld copies x %ld steps)%s\n",
                  s.steps, last, iterations, per, s.envs, long(config.steps_per_env),
                  first > 0 ? (", from step " + std::to_string(first)).c_str() : "");

      // Evaluation: its own copies and seeds, the training normaliser's statistics frozen in.
      const bool evaluating = s.eval_every > 0;
      const Index eval_copies = evaluating ? Index(std::min<long>(s.eval_episodes, 64)) : 1;
      examples::NormalizedEnvs<E> eval_envs(b, eval_copies, 1, config.gamma, config.normalization_clip);
      eval_envs.obs.set_training(false);
      rl::GaussianActor<Policy> eval_actor(policy, eval_copies);
      long evaluation_count = 0;
      double best = -std::numeric_limits<double>::infinity();
      for (double v : log.column("eval/mean_reward"))
        if (std::isfinite(v)) best = std::max(best, v), ++evaluation_count;
      auto evaluate = [&](long iteration, long timesteps) {
        rl::EvaluationResult r;
        const std::uint64_t seed = std::uint64_t(s.seed + s.eval_seed + evaluation_count++ * 7919);
        if (config.normalize_observations) {
          eval_envs.obs.load_state(envs.obs.state());
          r = rl::evaluate(eval_envs.obs, eval_actor, s.eval_episodes, seed, true);
        } else {
          r = rl::evaluate(eval_envs.raw, eval_actor, s.eval_episodes, seed, true);
        }
        for (std::size_t k = 0; k < r.returns.size(); ++k)
          evaluations.append({iteration, timesteps, long(k), r.returns[k], long(r.lengths[k])});
        return r;
      };

      run::StopSignal stop;  // SIGINT, SIGTERM, SIGHUP: finish the iteration, save, exit
      io::Progress progress(std::max(last - first, 1L), "train", 1.0);
      const long every = s.checkpoint_every;
      long next_checkpoint = (first / every + 1) * every;
      long next_eval = evaluating ? (first / s.eval_every + 1) * s.eval_every : 0;
      double rollout_seconds = 0, update_seconds = 0;
      try {
        ppo.learn(s.steps, [&](const rl::IterationStats& st) {
          Row row{st};
          if (root)  // every rank's episodes (Ppo gathers them)
            for (const auto& e : ppo.finished_episodes())
              episodes.append({st.iteration, e.timesteps, long(e.copy), e.episode_return, e.length});
          // On schedule and at the run's end; not at a stop (a resumed run must log as an
          // uninterrupted one does).
          const bool final = st.total_timesteps >= s.steps;
          if (evaluating && (st.total_timesteps >= next_eval || final)) {
            double better = 0;  // rank 0 evaluates; every rank joins the save
            if (root) {
              const rl::EvaluationResult r = evaluate(st.iteration, st.total_timesteps);
              row.eval_return = r.mean_return, row.eval_length = r.mean_length;
              if (r.mean_return > best) best = r.mean_return, better = 1;
            }
            comm.broadcast(std::span<double>(&better, 1), 0);
            next_eval = (st.total_timesteps / s.eval_every + 1) * s.eval_every;
            if (better > 0) save(dir.file("best.safetensors"));
          }
          progress.update(st.total_timesteps - first,
                          {{"ep_rew_mean", st.ep_rew_mean}, {"ep_len", st.ep_len_mean},
                           {"eval", row.eval_return}});
          if (root) log.append(row);
          rollout_seconds += st.rollout_seconds, update_seconds += st.update_seconds;
          if (st.total_timesteps >= next_checkpoint) {
            if (root) log.sync();
            save(ckpt);
            if (s.keep_checkpoints)
              save(dir.file("checkpoint-" + std::to_string(st.total_timesteps) + ".safetensors"));
            next_checkpoint = (st.total_timesteps / every + 1) * every;
          }
          if (inject_nan > 0 && st.iteration == inject_nan) {
            auto& p = ppo.optimizer().params()[0];
            std::fprintf(stderr, "odm train: --debug-inject-nan: parameter '%s' set to NaN after "
                                 "iteration %ld\n", p.name.c_str(), st.iteration);
            p.slot->value[0] = std::numeric_limits<float>::quiet_NaN();
          }
          double stopping = stop.requested() ? 1 : 0;  // a signal to any rank stops them all
          comm.sum(std::span<double>(&stopping, 1));
          return stopping == 0;
        });
        save(ckpt);
        if (!root) return 0;
        examples::write_learning_curve(log, dir.file("learning_curve.svg"),
                                       "PPO on " + examples::body_label(body) + " (seed " + std::to_string(s.seed) + ")",
                                       s.eval_episodes);  // no paths in titles
      } catch (const std::exception& e) {  // a fault: the last good checkpoint stays as it was
        const std::string why = std::string("odm train: stopped: ") + e.what() + "\nthe last good checkpoint is " +
                                (std::filesystem::exists(ckpt) ? ckpt : "(none yet)");
        if (ranks > 1) comm.abort(why);  // the other ranks may wait in a collective: end them all
        std::fprintf(stderr, "%s\n", why.c_str());
        return 1;
      }
      if (stop.requested()) std::printf("stopped by %s: ", stop.name());
      std::printf("%s at step %ld: ep_rew_mean %.3f; wrote %s, progress.csv, learning_curve.svg\n",
                  stop.requested() ? "interrupted" : "done", ppo.timesteps(), ppo.stats().ep_rew_mean,
                  ckpt.c_str());
      if (evaluating && std::isfinite(best))
        std::printf("best evaluation: return %.3f; kept as %s\n", best, dir.file("best.safetensors").c_str());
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
                "  train     train with PPO (odm train --help; under mpirun -np N, data-parallel), or --algo metamorph|dt\n"
                "  pretrain  pretrain an ODM model on pioneers' datasets (odm pretrain --help; under mpirun, data-parallel)\n"
                "  finetune  train an ODM model online with PPO, pretrained or not (odm finetune --help; under mpirun, data-parallel)\n"
                "  eval      evaluate a checkpoint or the Random baseline (odm eval --help)\n"
                "  render    pictures of a checkpoint or Random on a MuJoCo body (odm render --help)\n"
                "  collect   a pioneer and its D4RL levels of data (odm collect --help)\n"
                "  dataset   a dataset file's statistics (odm dataset info FILE)\n"
                "  generate  new Unimal-like bodies as MJCF (odm generate --count N --seed S --out DIR)\n");
    return command.empty() ? 2 : 0;
  }
  std::optional<examples::Job> job;
  try {
    job.emplace(argc, argv);
    // Offline algorithms read their own flags (dt_command.hpp); PPO's settings table the rest.
    if (command == "train" && examples::algo_flag(argc - 1, argv + 1) == "dt") return examples::train_dt(argc - 1, argv + 1, job->comm());
    if (command == "train") return train(argc - 1, argv + 1, *job);
    if (command == "eval") return examples::evaluate(argc - 1, argv + 1);
    if (command == "pretrain") return examples::pretrain(argc - 1, argv + 1, job->comm());
    if (command == "finetune") return examples::finetune(argc - 1, argv + 1, job->comm());
    if (command == "render") return examples::render(argc - 1, argv + 1);
    if (command == "collect") return examples::collect(argc - 1, argv + 1);
    if (command == "dataset") return examples::dataset_command(argc - 1, argv + 1);
    if (command == "generate") return examples::generate(argc - 1, argv + 1);
    std::fprintf(stderr, "odm: unknown command '%s' (known: train, pretrain, finetune, eval, render, collect, dataset, generate)\n", printable(command).c_str());
    return 2;
  } catch (const IoError& e) {  // the machine failed (a full disk, a file-size limit): status 1
    if (job && job->ranks() > 1) job->comm().abort("odm " + command + ": " + e.what());
    std::fprintf(stderr, "odm %s: %s\n", command.c_str(), e.what());
    return 1;
  } catch (const std::exception& e) {  // the input is wrong: status 2
    if (job && job->ranks() > 1) job->comm().abort("odm " + command + ": " + e.what());
    std::fprintf(stderr, "odm %s: %s\n", command.c_str(), e.what());
    return 2;
  }
}
