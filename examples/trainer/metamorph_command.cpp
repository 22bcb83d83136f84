// `odm train --algo metamorph` and `odm eval` of its checkpoints (metamorph_command.hpp).
//
// The bodies: --unimal DIR takes every .xml in DIR (or DIR/xml) as one set trained at once (a
// comma-separated list of folders and files: all of them; examples/trainer/multi_body_run.hpp), in a
// padded layout of MetaMorph's 12 limbs x 52 features, 24 action slots, proprioception only on
// flat ground; --unimal FILE or --body NAME one body, in its own layout. Settings come from the
// same table as `odm train` (preset metamorph unless --preset says otherwise; 32 copies unless
// --envs); the model's size from --metamorph-model W,L,F (default MetaMorph's 128,5,1024).
// Observations (proprioception) and rewards are always normalised, as MetaMorph does.
// The run directory holds progress.csv (PPO's columns plus the mean over bodies of each body's
// last 10 returns), episodes.csv (every finished episode with its body), bodies.csv (index and
// name), checkpoint.safetensors (exact resume through --resume) and learning_curve.svg.
// Under `mpirun -np N` (docs/design/0064) each rank steps envs / N of the copies (copy i runs the
// body it runs in one process), PPO averages the gradients over the ranks, rank 0 gathers every
// rank's episodes in one process's order and alone writes; a checkpoint holds every rank's state.
#include "metamorph_command.hpp"

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <map>
#include <optional>
#include <sstream>
#include <type_traits>

#include "../common/bodies.hpp"
#include "../common/settings.hpp"
#include "../common/unimal_files.hpp"
#include "command_line.hpp"
#include "job.hpp"
#include "multi_body_run.hpp"
#include "odm/env/multi_body_env.hpp"
#include "odm/env/normalize_observation.hpp"
#include "odm/env/scale_reward.hpp"
#include "odm/io/checkpoint.hpp"
#include "odm/io/progress.hpp"
#include "odm/io/svg_plot.hpp"
#include "odm/rl/evaluate.hpp"
#include "odm/rl/gaussian_actor.hpp"
#include "odm/rl/metamorph_actor_critic.hpp"
#include "odm/rl/ppo.hpp"
#include "odm/rl/ppo_columns.hpp"
#include "odm/run/progress_log.hpp"
#include "odm/run/run_checkpoint.hpp"
#include "odm/run/run_directory.hpp"
#include "odm/run/stop_signal.hpp"

namespace odm::examples {
namespace {

using MetamorphPolicy = rl::MetamorphActorCritic<float>;
constexpr Index kUnimalTokens = 12;  // MetaMorph's MAX_LIMBS for its Unimal bodies
constexpr std::size_t kRecent = 10;  // episodes per body in the per-body mean

// What decides a run's layout and model, kept in its checkpoint.
struct Setup {
  std::vector<std::string> bodies;  // body names as with_body() takes them
  std::string label;                // "unimal-set-<dir>" or the one body's label
  Index tokens = 0;                 // K (0: the largest body's)
  Index slots = 0;                  // m (0: the largest body's)
  bool exteroception = true;
  rl::MetamorphConfig model;

  io::Metadata entries() const {
    std::string names;
    for (const auto& b : bodies) names += (names.empty() ? "" : "\n") + b;
    return {{"odm.bodies", names},
            {"odm.metamorph.tokens", std::to_string(tokens)},
            {"odm.metamorph.slots", std::to_string(slots)},
            {"odm.metamorph.exteroception", exteroception ? "1" : "0"},
            {"odm.metamorph.model", std::to_string(model.width) + "," + std::to_string(model.layers) + "," +
                                        std::to_string(model.ffn) + "," + std::to_string(model.extero_width)}};
  }
  static Setup from(const run::RunMetadata& m) {
    Setup s;
    std::istringstream in(m.text("odm.bodies"));
    for (std::string line; std::getline(in, line);) s.bodies.push_back(line);
    s.label = m.text("odm.body");
    s.tokens = m.integer("odm.metamorph.tokens", 0, 4096);
    s.slots = m.integer("odm.metamorph.slots", 0, 4096);
    s.exteroception = m.integer("odm.metamorph.exteroception", 0, 1) == 1;
    s.model = parse_model(m.text("odm.metamorph.model"), m.source());
    return s;
  }
  static rl::MetamorphConfig parse_model(const std::string& text, const std::string& where) {
    rl::MetamorphConfig c;
    std::vector<long> v;
    std::istringstream in(text);
    for (std::string item; std::getline(in, item, ',');) {
      try {
        v.push_back(std::stol(item));
      } catch (const std::exception&) {
        throw std::invalid_argument(where + ": '" + printable(text) + "' is not W,L,F[,X] (whole numbers)");
      }
    }
    if (v.size() < 3 || v.size() > 4)
      throw std::invalid_argument(where + ": '" + printable(text) + "' is not W,L,F[,X]: width, layers, "
                                  "feed-forward width[, exteroception width]");
    c.width = v[0], c.layers = v[1], c.ffn = v[2];
    if (v.size() == 4) c.extero_width = v[3];
    try {
      c.validate();
    } catch (const ValueError& e) {
      throw std::invalid_argument(where + ": " + e.what());
    }
    return c;
  }
};

long cl_envs(const TrainCommandLine& cl) {
  Settings s;
  s.apply(cl.settings);
  return s.values().envs;
}

bool is_unimal_flat(const std::string& name) {
  return name.starts_with(kUnimalPrefix) && name.find(kTaskSeparator) == std::string::npos;
}

// The bodies of --unimal DIR, --unimal FILE or --body NAME.
Setup body_setup(const TrainCommandLine& cl) {
  Setup s;
  const std::string unimal = cl.flag("unimal", "");
  std::error_code ec;
  if (!unimal.empty() && (std::filesystem::is_directory(unimal, ec) || unimal.find(',') != std::string::npos)) {
    if (cl.flag("task", "flat") != "flat")
      throw std::invalid_argument("--task: a set of Unimal bodies trains on flat ground only here");
    UnimalSet set = unimal_set(unimal);
    s.bodies = std::move(set.bodies);
    s.label = std::move(set.label);
  } else {
    s.bodies.push_back(body_name(cl.flag("body", ""), unimal, cl.flag("task", "flat")));
    s.label = body_label(s.bodies.front());
  }
  const bool unimal_flat = std::all_of(s.bodies.begin(), s.bodies.end(), is_unimal_flat);
  s.tokens = unimal_flat ? kUnimalTokens : 0;
  s.exteroception = !unimal_flat;
  s.model = Setup::parse_model(cl.flag("metamorph_model", "128,5,1024"), "--metamorph-model");
  return s;
}

template <class E>
struct Envs {
  using Multi = env::MultiBodyEnv<E>;
  using Obs = env::NormalizeObservation<Multi>;
  using Reward = env::ScaleReward<Obs>;
  Envs(const Setup& s, std::vector<typename Multi::BodySpec> specs, Index copies, int threads, double gamma, double clip)
      : raw(std::move(specs), copies, threads, s.tokens, s.exteroception, s.slots),
        obs(raw, clip, 1e-8, raw.layout().proprioception()), reward(obs, gamma, clip) {}
  Multi raw;
  Obs obs;
  Reward reward;
};

struct MetamorphRow {
  rl::IterationStats ppo;
  double body_mean = std::numeric_limits<double>::quiet_NaN();
  double bodies_seen = 0;
};
std::vector<run::Column<MetamorphRow>> metamorph_row_columns() {
  std::vector<run::Column<MetamorphRow>> columns;
  for (const auto& c : rl::ppo_columns())
    columns.push_back({c.name, [f = c.value](const MetamorphRow& r) { return f(r.ppo); }, c.kind});
  columns.push_back({"rollout/body_mean_return", [](const MetamorphRow& r) { return r.body_mean; }});
  columns.push_back({"rollout/bodies_seen", [](const MetamorphRow& r) { return r.bodies_seen; }, run::integer});
  return columns;
}
template <class E>
int run_training(const Setup& setup, std::vector<typename env::MultiBodyEnv<E>::BodySpec> specs,
                 TrainSettings s, const std::string& label, const std::string& provenance,
                 const std::optional<run::RunMetadata>& resumed, const std::string& resume,
                 const std::string& out, bool overwrite, dist::Communicator& comm) {
  const rl::PpoConfig& config = s.ppo;
  const int ranks = comm.size();
  const bool root = comm.is_root();
  if (!config.normalize_observations || !config.normalize_rewards)
    throw std::invalid_argument("--algo metamorph normalises observations (proprioception) and rewards, "
                                "as MetaMorph does; normalize_observations and normalize_rewards must stay true");
  if (s.envs % ranks != 0)
    throw std::invalid_argument("--envs " + std::to_string(s.envs) + " does not split over " + std::to_string(ranks) +
                                " ranks (each rank steps envs / ranks copies)");
  const Index local = Index(s.envs / ranks);
  Envs<E> envs(setup, std::move(specs), local, int(s.threads), config.gamma, config.normalization_clip);
  envs.raw.set_first_copy(Index(comm.rank()) * local);
  if (ranks > 1) envs.obs.set_communicator(&comm), envs.reward.set_communicator(&comm);
  const RankRunFolder run_dir(out, root, resumed.has_value(), overwrite);  // rank 0 alone writes
  auto file = [&](const char* name) { return run_dir.file(name); };
  const std::string ckpt = file("checkpoint.safetensors");
  Setup stored = setup;  // with the layout's K and m as built, for evaluation on one body alone
  stored.tokens = envs.raw.layout().tokens, stored.slots = envs.raw.layout().slots;
  MetamorphPolicy policy(envs.raw.morphology(), setup.model);
  std::mt19937_64 init{std::uint64_t(s.seed)};
  policy.reset(init);
  rl::Ppo ppo(envs.reward, policy, config, std::uint64_t(s.seed), comm);
  run::ProgressLog<MetamorphRow> log(file("progress.csv"), metamorph_row_columns());
  run::ProgressLog<BodyEpisodeRow> episodes(file("episodes.csv"), body_episode_columns());
  const Index B = envs.raw.bodies();
  if (root) io::write_file_atomically(file("bodies.csv"), bodies_csv(setup.bodies));
  PerBodyReturns per_body(B, kRecent);
  auto save = [&](const std::string& path) {  // every rank calls it: it gathers their states
    const std::vector<std::string> states = comm.gather(run::save_run_state(ppo, envs.reward));
    if (!root) return;
    std::ostringstream rng;
    rng << ppo.rng();
    io::Metadata meta = {{"odm.body", setup.label},
                         {"odm.algo", "metamorph"},
                         {"odm.preset", label},
                         {"odm.config", stored_text(s, label)},
                         {"odm.seed", std::to_string(s.seed)},
                         {"odm.envs", std::to_string(s.envs)},
                         {"odm.iteration", std::to_string(ppo.iteration())},
                         {"odm.timesteps", std::to_string(ppo.timesteps())},
                         {"odm.n_updates", std::to_string(ppo.stats().n_updates)},
                         {"odm.rng", rng.str()}};
    meta.merge(stored.entries());
    meta.merge(run::normaliser_entries("odm.obs_norm", envs.obs.state()));
    meta.merge(run::normaliser_entries("odm.reward_norm", envs.reward.state()));
    for (int r = 0; r < ranks; ++r)
      if (!states[std::size_t(r)].empty()) meta.emplace(run::run_state_key(r), states[std::size_t(r)]);
    if (ranks > 1) meta.emplace("odm.ranks", std::to_string(ranks));
    io::save_checkpoint<float>(path, policy, ppo.optimizer(), meta);
  };
  if (resumed) {
    io::load_checkpoint<float>(resume, policy, ppo.optimizer());
    envs.obs.load_state(resumed->normaliser("odm.obs_norm", envs.raw.layout().proprioception()));
    envs.reward.load_state(resumed->normaliser("odm.reward_norm", 1));
    if (!run::restore_run_state(*resumed, ppo, envs.reward, run::run_state_key(comm.rank())))
      throw std::invalid_argument("--resume: " + resume + " holds no run state to continue exactly");
    if (root) log.resume(double(ppo.iteration())), episodes.resume(double(ppo.iteration()));
    const auto bodies = episodes.column("body"), returns = episodes.column("return");
    for (std::size_t k = 0; k < bodies.size(); ++k) per_body.add(Index(bodies[k]), returns[k]);
    std::printf("resumed %s at step %ld (run state restored: continues exactly)\n", resume.c_str(), ppo.timesteps());
  } else if (root) {
    log.start();
    episodes.start();
  }
  const long first = ppo.timesteps();
  const long per = s.envs * long(config.steps_per_env);
  const long iterations = s.steps > first ? (s.steps - first + per - 1) / per : 0;
  std::printf("odm train --algo metamorph: %ld bodies (%s), layout K %ld x n %ld, m %ld, x %ld; model %ld wide, "
              "%ld layers, ffn %ld; %ld copies, preset '%s', seed %ld -> %s\n",
              long(B), setup.label.c_str(), long(envs.raw.layout().tokens), long(envs.raw.layout().features),
              long(envs.raw.layout().slots), long(envs.raw.layout().extero), long(setup.model.width),
              long(setup.model.layers), long(setup.model.ffn), s.envs, label.c_str(), s.seed, out.c_str());
  if (ranks > 1)
    std::printf("data parallel: %d ranks x %ld copies, %d shards, %zu bytes per gradient collective\n", ranks,
                long(local), config.shards, ppo.allreduce_bytes());
  std::printf("%s", provenance.c_str());
  if (root) io::write_file_atomically(file("settings.txt"), provenance);
  std::printf("budget: --steps %ld -> %ld iterations of %ld (%ld copies x %ld steps)%s\n", s.steps, iterations, per,
              s.envs, long(config.steps_per_env), first > 0 ? (", from step " + std::to_string(first)).c_str() : "");
  run::StopSignal stop;
  io::Progress progress(std::max(first + iterations * per - first, 1L), "train", 1.0);
  long next_checkpoint = (first / s.checkpoint_every + 1) * s.checkpoint_every;
  std::vector<env::BodyEpisode> finished;
  finished.reserve(std::size_t(4 * s.envs));
  std::string mine;  // this rank's episodes as text, for rank 0 (docs/design/0064)
  double rollout_seconds = 0, update_seconds = 0;
  try {
    ppo.learn(s.steps, [&](const rl::IterationStats& st) {
      finished.clear();
      envs.raw.take_episodes(finished);
      if (ranks > 1) gather_body_episodes(comm, finished, Index(comm.rank()) * local, mine);
      for (const auto& e : finished) {
        per_body.add(e.body, e.episode_return);
        episodes.append({st.iteration, st.total_timesteps, long(e.copy), long(e.body), e.episode_return, long(e.length)});
      }
      MetamorphRow row{st};
      std::tie(row.body_mean, row.bodies_seen) = per_body.mean();
      if (root) log.append(row);
      progress.update(st.total_timesteps - first, {{"ep_rew_mean", st.ep_rew_mean}, {"body_mean", row.body_mean}});
      rollout_seconds += st.rollout_seconds, update_seconds += st.update_seconds;
      if (st.total_timesteps >= next_checkpoint) {
        if (root) log.sync();
        save(ckpt);
        if (s.keep_checkpoints) save(file(("checkpoint-" + std::to_string(st.total_timesteps) + ".safetensors").c_str()));
        next_checkpoint = (st.total_timesteps / s.checkpoint_every + 1) * s.checkpoint_every;
      }
      double stopping = stop.requested() ? 1 : 0;  // a signal to any rank stops them all
      if (ranks > 1) comm.sum(std::span<double>(&stopping, 1));
      return stopping == 0;
    });
    save(ckpt);
  } catch (const std::exception& e) {  // a fault: the last good checkpoint stays as it was
    const std::string why = std::string("odm train: stopped: ") + e.what() + "\nthe last good checkpoint is " +
                            (std::filesystem::exists(ckpt) ? ckpt : "(none yet)");
    if (ranks > 1) comm.abort(why);  // the other ranks may wait in a collective: end them all
    std::fprintf(stderr, "%s\n", why.c_str());
    return 1;
  }
  if (!root) return stop.requested() ? 128 + stop.signal() : 0;
  const auto at = log.column("time/total_timesteps"), ret = log.column("rollout/ep_rew_mean"),
             bm = log.column("rollout/body_mean_return");
  std::vector<double> xs, ys, bx, by;
  for (std::size_t i = 0; i < at.size(); ++i) {
    if (std::isfinite(ret[i])) xs.push_back(at[i]), ys.push_back(ret[i]);
    if (std::isfinite(bm[i])) bx.push_back(at[i]), by.push_back(bm[i]);
  }
  io::SvgPlot plot("MetaMorph on " + setup.label + " (seed " + std::to_string(s.seed) + ")", "environment steps",
                   "episode return");
  plot.add("training (stochastic, last 100 episodes)", xs, ys);
  if (B > 1) plot.add("mean over bodies of each body's last 10", bx, by);
  plot.save(file("learning_curve.svg"));
  if (stop.requested()) std::printf("stopped by %s: ", stop.name());
  std::printf("%s at step %ld: ep_rew_mean %.3f, body mean %.3f over %ld bodies; wrote %s\n",
              stop.requested() ? "interrupted" : "done", ppo.timesteps(), ppo.stats().ep_rew_mean,
              per_body.mean().first, per_body.mean().second, ckpt.c_str());
  std::printf("time: rollouts %.2f s, updates %.2f s\n", rollout_seconds, update_seconds);
  return stop.requested() ? 128 + stop.signal() : 0;
}

}  // namespace

bool is_metamorph_checkpoint(const std::string& path) {
  if (!io::unreadable_reason(path).empty()) return false;
  const auto m = run::RunMetadata::read(path);
  return m.has("odm.algo") && m.text("odm.algo") == "metamorph";
}

int train_metamorph(int argc, char** argv, dist::Communicator& comm) {
  const int ranks = comm.size();
  const TrainCommandLine cl = parse_train_command_line(argc, argv);
  if (cl.help || cl.flag_switch("help", false)) {
    std::printf("odm train --algo metamorph (--unimal DIR | --unimal FILE | --body NAME) [--steps N] [--envs N]\n"
                "  [--preset metamorph] [--metamorph-model W,L,F[,X]] [--out DIR] [--resume CHECKPOINT] [settings]\n"
                "MetaMorph's transformer trained with PPO; --unimal DIR trains every .xml in DIR at once\n"
                "(docs/metamorph.md). The settings are odm train's (odm train --help lists them).\n");
    return 0;
  }
  for (const char* f : {"config", "body_settings", "debug_inject_nan"})
    if (cl.flags.count(f))
      throw std::invalid_argument(std::string("--") + f + " is not offered with --algo metamorph; give settings as flags");
  const std::string resume = cl.flag("resume", "");
  std::optional<run::RunMetadata> resumed;
  Setup setup;
  Settings settings;
  std::string label;
  if (!resume.empty()) {
    if (const std::string why = io::unreadable_reason(resume); !why.empty())
      throw std::invalid_argument("--resume: " + why);
    resumed = run::RunMetadata::read(resume);
    if (!resumed->has("odm.algo") || resumed->text("odm.algo") != "metamorph")
      throw std::invalid_argument("--resume: " + resume + " is not a MetaMorph run (--algo metamorph)");
    refuse_other_rank_count(*resumed, resume, ranks);
    setup = Setup::from(*resumed);
    label = resumed->text("odm.preset");
    TrainSettings saved = settings_from_stored(resumed->text("odm.config"), resume);
    saved.ppo.preset_name = label;
    settings.reset(rl::ppo_preset("metamorph").preset_name);
    settings.apply(cl.settings);  // run-scoped flags (steps, threads, checkpoint_every) may change
    const long steps = settings.values().steps, threads = settings.values().threads,
               every = settings.values().checkpoint_every;
    settings.replace_stored(saved, "checkpoint " + resume);
    settings.values().seed = resumed->integer("odm.seed", 0, 1L << 62);
    settings.values().envs = resumed->integer("odm.envs", 1, 4096);
    if (cl.given("envs") && settings.values().envs != cl_envs(cl))
      throw std::invalid_argument("--envs contradicts the run's " + std::to_string(settings.values().envs) +
                                  " copies in " + resume + "; drop --envs to resume");
    if (cl.given("steps")) settings.values().steps = steps;
    if (cl.given("threads")) settings.values().threads = threads;
    if (cl.given("checkpoint_every")) settings.values().checkpoint_every = every;
  } else {
    setup = body_setup(cl);
    const std::string preset = cl.flag("preset", "metamorph");
    settings.reset(preset);
    if (!cl.given("envs")) settings.values().envs = 32, settings.set_source("envs", "metamorph (32 copies)");
    settings.apply(cl.settings);
    label = preset;
    for (const auto& e : cl.settings.entries)
      if (e.setting->scope == Scope::stored) {
        label += " + flags";
        break;
      }
    settings.values().ppo.preset_name = label;
    if (ranks > 1 && !cl.given("shards") && settings.values().ppo.shards == 1) {
      settings.values().ppo.shards = ranks;  // one shard per rank unless asked otherwise
      settings.set_source("shards", "mpirun -np " + std::to_string(ranks));
    }
    settings.values().ppo.validate();
  }
  if (cl.flag_switch("list_settings", false)) {
    std::fputs(settings.provenance_text().c_str(), stdout);
    return 0;
  }
  const std::string out = cl.flag("out", "runs/metamorph-" + setup.label);
  const bool overwrite = cl.flag_switch("overwrite", false);
  const std::string provenance = settings.provenance_text();
  return with_body(setup.bodies.front(), [&]<class E>(const Body<E>&) {
    return run_training<E>(setup, specs_of<E>(setup.bodies), settings.values(), label, provenance, resumed, resume,
                           out, overwrite, comm);
  });
}

int evaluate_metamorph(const std::string& checkpoint, const std::string& body, long episodes, long seed,
                       long copies, bool stochastic, bool json) {
  const auto meta = run::RunMetadata::read(checkpoint);
  const Setup setup = Setup::from(meta);
  const TrainSettings settings = settings_from_stored(meta.text("odm.config"), checkpoint);
  std::vector<std::string> names;
  for (const auto& b : setup.bodies)
    if (body.empty() || b == body || body_label(b) == body) names.push_back(b);
  if (names.empty())
    throw std::invalid_argument("--body: the checkpoint has no body '" + printable(body) + "' (it has " +
                                std::to_string(setup.bodies.size()) + ", listed in its run's bodies.csv)");
  return with_body(names.front(), [&]<class E>(const Body<E>&) {
    auto specs = specs_of<E>(setup.bodies);
    double sum = 0;
    for (const auto& name : names) {
      const auto it = std::find_if(specs.begin(), specs.end(), [&](const auto& sp) { return sp.name == name; });
      // the training layout (K and m as stored), so the policy reads each body as in training
      rl::EvaluationResult r;
      const TrainingLayout layout{setup.tokens, setup.slots, setup.exteroception};
      const auto stats = [&](Index columns) { return meta.normaliser("odm.obs_norm", columns); };
      with_body_alone<E>(*it, layout, stats, settings.ppo.normalization_clip, Index(copies), [&](auto& norm) {
        MetamorphPolicy policy(norm.morphology(), setup.model);
        io::load_checkpoint<float>(checkpoint, policy, io::LoadOptions{.allow_extra = true});
        rl::GaussianActor<MetamorphPolicy> actor(policy, Index(copies));
        r = rl::evaluate(norm, actor, episodes, std::uint64_t(seed), !stochastic);
      });
      sum += r.mean_return;
      if (json)
        std::printf("{\"algo\": \"metamorph\", \"body\": \"%s\", \"episodes\": %ld, \"mode\": \"%s\", \"seed\": %ld, "
                    "\"mean_return\": %.17g, \"std_return\": %.17g, \"mean_length\": %.17g, \"std_length\": %.17g}\n",
                    body_label(name).c_str(), episodes, stochastic ? "stochastic" : "deterministic", seed,
                    r.mean_return, r.std_return, r.mean_length, r.std_length);
      else
        std::printf("metamorph on %s, %ld episodes (%s): return %.3f +- %.3f, length %.1f +- %.1f\n",
                    body_label(name).c_str(), episodes, stochastic ? "stochastic" : "deterministic", r.mean_return,
                    r.std_return, r.mean_length, r.std_length);
    }
    if (!json && names.size() > 1)
      std::printf("mean over %zu bodies: return %.3f\n", names.size(), sum / double(names.size()));
    return 0;
  });
}

}  // namespace odm::examples
