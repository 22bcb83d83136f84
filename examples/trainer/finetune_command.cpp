// `odm finetune`: the ODM model as PPO's actor and critic on one body, from a pretraining
// checkpoint (--from) or from scratch (the paper's "wo pretrain"), minimising
// L_ft = eta_1 L_PPO + eta_2 L_pretrain (rl::Ppo with rl::OdmActorCritic's pretraining loss,
// docs/design/0066). The run machinery is odm train's: run directory, progress.csv (its columns
// plus train/pretrain_loss), episodes.csv, evaluations.csv, learning_curve.svg, checkpoints with
// the whole run state (exact --resume), the stop signal. docs/finetuning.md.
// Under `mpirun -np N` (docs/design/0064) each rank steps envs / N copies, PPO averages the
// gradients over the ranks (shards = ranks unless --shards), rank 0 alone prints, evaluates and
// writes, and a checkpoint holds every rank's run state.
#include "finetune_command.hpp"

#include <algorithm>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <functional>
#include <limits>
#include <map>
#include <sstream>

#include "../common/bodies.hpp"
#include "../common/cli.hpp"
#include "eval_command.hpp"
#include "job.hpp"
#include "odm/io/checkpoint.hpp"
#include "odm/io/progress.hpp"
#include "odm/kernels/threads.hpp"
#include "odm/rl/evaluate.hpp"
#include "odm/rl/odm_actor_critic.hpp"
#include "odm/rl/ppo.hpp"
#include "odm/rl/windowed_actor.hpp"
#include "odm/run/run_checkpoint.hpp"
#include "odm/run/run_directory.hpp"
#include "odm/run/stop_signal.hpp"
#include "multi_body_run.hpp"
#include "odm/env/scale_reward.hpp"
#include "ppo_run_logs.hpp"
#include "pretrain_settings.hpp"

namespace odm::examples {
namespace {

using Model = model::OdmModel<float>;
using OdmPolicy = rl::OdmActorCritic<float>;

// What a finetuning run is. Stored in its checkpoints as "key = value" lines (odm.finetune.settings).
struct FinetuneSettings {
  std::string preset = "tuned";
  std::string body = "reacher2";
  std::string from;             // a pretraining checkpoint; empty: from scratch (wo pretrain)
  std::string model = "small";  // model sizes from scratch (with --from: the checkpoint's)
  std::string freeze = "none";  // none, backbone
  long steps = 200'000, envs = 8, seed = 0, checkpoint_every = 50'000, eval_every = 0,
       eval_episodes = 100, threads = 1;
  double eta_i = 1.0, eta_p = 0.1;  // the pretraining loss's own weights
  double log_std_init = 0.0;        // the Gaussian's starting log-std (pretraining never trains it)
  rl::PpoConfig ppo;
};

// The two presets. paper: its table (PpoConfig::paper: gamma 0.90, eps 0.1, beta 0.1, lambda 0.1,
// eta_A -1, eta_C 0.1, lr 5e-4, AdamW wd 0.01, T = 1000 per actor) with 32 actors and eta_1 1,
// eta_2 1e-5. tuned: SB3's PPO at a rollout of 8 x 256 steps, minibatch 256, 5 epochs, with the
// paper's eta_2 and weight decay: the settings docs/finetuning.md measured learning.
FinetuneSettings finetune_preset(const std::string& name) {
  FinetuneSettings s;
  if (name == "tuned") {
    s.ppo = rl::PpoConfig::sb3();
    s.ppo.steps_per_env = 256;
    s.ppo.minibatch = 256;
    s.ppo.epochs = 5;
    s.ppo.weight_decay = 0.01;
    s.ppo.normalize_observations = s.ppo.normalize_rewards = true;
    s.log_std_init = -1.0;
  } else if (name == "paper") {
    s.preset = "paper";
    s.ppo = rl::PpoConfig::paper();
    s.envs = 32;
  } else {
    throw std::invalid_argument("--preset: unknown finetuning preset '" + printable(name) + "' (known: tuned, paper)");
  }
  s.ppo.preset_name = s.preset;
  s.ppo.loss.ppo_weight = 1.0;
  s.ppo.loss.auxiliary_weight = 1e-5;
  return s;
}

struct Key {
  std::string name, allowed, help;
  std::function<void(FinetuneSettings&, const std::string&)> read;
  std::function<std::string(const FinetuneSettings&)> write;
};

std::string shortest(double x) {
  for (int p = 6; p <= 17; ++p) {
    std::ostringstream os;
    os.precision(p);
    os << x;
    if (p == 17 || std::strtod(os.str().c_str(), nullptr) == x) return os.str();
  }
  return {};
}
double real_of(const std::string& key, const std::string& v, double lo, double hi) {
  char* end = nullptr;
  const double x = std::strtod(v.c_str(), &end);
  if (v.empty() || end != v.c_str() + v.size() || !std::isfinite(x) || x < lo || x > hi)
    throw std::invalid_argument(key + ": '" + printable(v) + "' is not a number in [" + shortest(lo) + ", " +
                                shortest(hi) + "]");
  return x;
}
long whole_of(const std::string& key, const std::string& v, long lo, long hi) {
  char* end = nullptr;
  const long x = std::strtol(v.c_str(), &end, 10);
  if (v.empty() || end != v.c_str() + v.size() || x < lo || x > hi)
    throw std::invalid_argument(key + ": '" + printable(v) + "' is not a whole number in [" + std::to_string(lo) +
                                ", " + std::to_string(hi) + "]");
  return x;
}

const std::vector<Key>& keys() {
  using S = FinetuneSettings;
  auto whole = [](std::string n, std::function<long&(S&)> f, long lo, long hi, std::string help) {
    return Key{n, "[" + std::to_string(lo) + ", " + std::to_string(hi) + "]", std::move(help),
               [=](S& s, const std::string& v) { f(s) = whole_of(n, v, lo, hi); },
               [=](const S& s) { return std::to_string(f(const_cast<S&>(s))); }};
  };
  auto real = [](std::string n, std::function<double&(S&)> f, double lo, double hi, std::string help) {
    return Key{n, "[" + shortest(lo) + ", " + shortest(hi) + "]", std::move(help),
               [=](S& s, const std::string& v) { f(s) = real_of(n, v, lo, hi); },
               [=](const S& s) { return shortest(f(const_cast<S&>(s))); }};
  };
  auto choice = [](std::string n, std::function<std::string&(S&)> f, std::vector<std::string> allowed, std::string help) {
    std::string list;
    for (const auto& a : allowed) list += (list.empty() ? "" : ", ") + a;
    return Key{n, list, std::move(help),
               [=](S& s, const std::string& v) {
                 for (const auto& a : allowed)
                   if (v == a) return void(f(s) = v);
                 throw std::invalid_argument(n + ": '" + printable(v) + "' (known: " + list + ")");
               },
               [=](const S& s) { return f(const_cast<S&>(s)); }};
  };
  static const std::vector<Key> table = {
      choice("freeze", [](S& s) -> std::string& { return s.freeze; }, {"none", "backbone"},
             "backbone: train only the body's modules (tokenizers, projectors, value head, log-std)"),
      choice("model", [](S& s) -> std::string& { return s.model; }, {"small", "tiny", "paper", "code"},
             "model sizes from scratch (with --from the checkpoint's sizes hold)"),
      whole("steps", [](S& s) -> long& { return s.steps; }, 1, 1L << 40, "environment steps of training (the few-shot budget)"),
      whole("envs", [](S& s) -> long& { return s.envs; }, 1, 4096, "parallel copies (the paper's N actors)"),
      {"shards", "[1, 4096]", "random streams over equal blocks of the copies (default 1; under mpirun -np N: N); "
       "one process with N shards is the run mpirun -np N makes",
       [](S& s, const std::string& v) { s.ppo.shards = int(whole_of("shards", v, 1, 4096)); },
       [](const S& s) { return std::to_string(s.ppo.shards); }},
      whole("seed", [](S& s) -> long& { return s.seed; }, 0, 1L << 62, "initialisation, actions, environments"),
      whole("checkpoint_every", [](S& s) -> long& { return s.checkpoint_every; }, 1, 1L << 40, "steps between checkpoints"),
      whole("eval_every", [](S& s) -> long& { return s.eval_every; }, 0, 1L << 40,
            "steps between deterministic evaluations (0: at the start and the end only)"),
      whole("eval_episodes", [](S& s) -> long& { return s.eval_episodes; }, 0, 1'000'000,
            "deterministic evaluation episodes at the start, every eval_every and at the end (0: none)"),
      whole("steps_per_env", [](S& s) -> long& { return s.ppo.steps_per_env; }, 1, 1'000'000,
            "rollout steps of each copy per iteration (the paper's T)"),
      whole("minibatch", [](S& s) -> long& { return s.ppo.minibatch; }, 1, 1L << 30, "windows per gradient step"),
      {"epochs", "[1, 1000]", "passes over each rollout",
       [](S& s, const std::string& v) { s.ppo.epochs = int(whole_of("epochs", v, 1, 1000)); },
       [](const S& s) { return std::to_string(s.ppo.epochs); }},
      real("lr", [](S& s) -> double& { return s.ppo.lr; }, 0, 1, "AdamW learning rate (the paper: 5e-4)"),
      real("weight_decay", [](S& s) -> double& { return s.ppo.weight_decay; }, 0, 1, "AdamW's decoupled weight decay (the paper: 0.01)"),
      real("gamma", [](S& s) -> double& { return s.ppo.gamma; }, 0, 1, "discount (the paper: 0.90)"),
      real("lambda", [](S& s) -> double& { return s.ppo.lambda; }, 0, 1, "GAE lambda (the paper: 0.1)"),
      real("clip", [](S& s) -> double& { return s.ppo.loss.clip; }, 1e-6, 0.999, "PPO's ratio clip epsilon (the paper: 0.1)"),
      real("kl_coef", [](S& s) -> double& { return s.ppo.loss.kl_coef; }, 0, 1e6, "KL penalty beta (the paper: 0.1)"),
      real("critic_coef", [](S& s) -> double& { return s.ppo.loss.critic_coef; }, 0, 1e6, "eta_C (the paper: 0.1)"),
      real("entropy_coef", [](S& s) -> double& { return s.ppo.loss.entropy_coef; }, -1e6, 1e6, "entropy bonus"),
      real("max_grad_norm", [](S& s) -> double& { return s.ppo.max_grad_norm; }, 0, 1e6, "gradient-norm clip (0: off)"),
      real("eta_1", [](S& s) -> double& { return s.ppo.loss.ppo_weight; }, 0, 1e6, "weight of L_PPO (the paper: 1)"),
      real("eta_2", [](S& s) -> double& { return s.ppo.loss.auxiliary_weight; }, 0, 1e6,
           "weight of L_pretrain on the rollout's windows (the paper: 1e-5; 0: PPO alone)"),
      real("log_std_init", [](S& s) -> double& { return s.log_std_init; }, -20, 2,
           "the action Gaussian's starting log-std (pretraining leaves it untrained; the paper names none: 0)"),
      real("eta_i", [](S& s) -> double& { return s.eta_i; }, 0, 1e6, "L_pretrain's imitation weight (the paper: 1)"),
      real("eta_p", [](S& s) -> double& { return s.eta_p; }, 0, 1e6, "L_pretrain's state-prediction weight (the paper: 0.1)"),
  };
  return table;
}

// Every value, as lines that read back as the same run (the preset, body and --from first).
std::string settings_text(const FinetuneSettings& s) {
  std::string t = "preset = " + s.preset + "\nbody = " + s.body + "\nfrom = " + s.from + "\n";
  for (const auto& k : keys()) t += k.name + " = " + k.write(s) + "\n";
  return t;
}
FinetuneSettings settings_from_text(const std::string& text, const std::string& source) {
  std::map<std::string, std::string> values;
  std::istringstream in(text);
  for (std::string line; std::getline(in, line);) {
    const auto eq = line.find(" = ");
    if (eq == std::string::npos) throw io::CheckpointError(source + ": settings line '" + printable(line, 60) + "' is not 'key = value'");
    values[line.substr(0, eq)] = line.substr(eq + 3);
  }
  for (const char* k : {"preset", "body", "from"})
    if (!values.count(k)) throw io::CheckpointError(source + ": the stored settings have no '" + std::string(k) + "'");
  FinetuneSettings s = finetune_preset(values["preset"]);
  s.body = values["body"], s.from = values["from"];
  for (const auto& k : keys()) {
    if (!values.count(k.name) && k.name == "shards") continue;  // a run from before shards: 1
    if (!values.count(k.name)) throw io::CheckpointError(source + ": the stored settings have no '" + k.name + "'");
    k.read(s, values[k.name]);
  }
  return s;
}

std::string help_text() {
  std::string h =
      "odm finetune: the ODM model trained online with PPO on one body (docs/finetuning.md)\n\n"
      "usage: odm finetune --body B [--from PRETRAINED.safetensors] [--preset tuned|paper] [--out DIR]\n"
      "                    [--resume CHECKPOINT] [--overwrite] [--KEY VALUE ...]\n"
      "       odm finetune --unimal DIR_OR_FILE[,...] ...   many Unimal bodies at once, one policy (a folder: all its bodies)\n"
      "  --from CKPT     an `odm pretrain` checkpoint: its backbone, and the body's modules where it has\n"
      "                  them (a new body gets fresh modules); the value head starts fresh. Without it:\n"
      "                  from scratch (the paper's 'wo pretrain')\n"
      "  --preset NAME   tuned (default: SB3's PPO at 8 x 256 steps) or paper (its table, 32 actors)\n"
      "  --resume CKPT   continue a run bit for bit with its own settings\n"
      "  --threads N     kernel threads\n\nsettings:\n";
  const FinetuneSettings t = finetune_preset("tuned"), p = finetune_preset("paper");
  for (const auto& k : keys())
    h += "  --" + k.name + " (" + k.allowed + "; tuned " + k.write(t) + ", paper " + k.write(p) + "): " + k.help + "\n";
  return h;
}

// The model's sizes as config lines ("model = ...", "layout = ...", "prompt = ...", "timesteps = ..."),
// and back.
std::string model_text(const PretrainSettings& p) {
  return "model = " + p.model_preset + "\nlayout = " + std::string(model::layout_name(p.model.layout)) +
         "\nprompt = " + (p.model.prompt ? "true" : "false") +
         "\ntimesteps = " + std::string(model::timestep_origin_name(p.model.timestep_origin)) + "\n";
}
model::ModelConfig model_from_text(const std::string& text, const std::string& source) {
  PretrainSettings p;
  std::istringstream in(text);
  std::vector<std::pair<std::string, std::string>> kv;
  for (std::string line; std::getline(in, line);) {
    const auto eq = line.find(" = ");
    if (eq == std::string::npos) throw io::CheckpointError(source + ": model line '" + printable(line, 60) + "' is not 'key = value'");
    kv.push_back({line.substr(0, eq), line.substr(eq + 3)});
  }
  for (const auto& [k, v] : kv)
    if (k == "model") find_pretrain_key("model")->read(p, v);
  // Finetuning checkpoints from before the key existed acted and trained on episode steps.
  p.model.timestep_origin = model::TimestepOrigin::episode;
  for (const auto& [k, v] : kv)
    if (k != "model") {
      const PretrainKey* key = find_pretrain_key(k);
      if (!key || (k != "layout" && k != "prompt" && k != "timesteps")) throw io::CheckpointError(source + ": unknown model key '" + printable(k) + "'");
      key->read(p, v);
    }
  return p.model;
}

model::BodyFamily family_from_text(const std::string& line, const std::string& source) {
  std::istringstream l(line);
  model::BodyFamily f;
  if (!(l >> f.name >> f.joints >> f.obs_per_joint >> f.act_per_joint >> f.extero))
    throw io::CheckpointError(source + ": family '" + printable(line, 60) + "' is not 'name K n m x'");
  return f;
}
std::string family_text(const model::BodyFamily& f) {
  return f.name + " " + std::to_string(f.joints) + " " + std::to_string(f.obs_per_joint) + " " +
         std::to_string(f.act_per_joint) + " " + std::to_string(f.extero);
}

// The model a run trains, one family (the body's), and where its start came from.
struct Start {
  std::unique_ptr<Model> model;
  model::BodyFamily family;
  std::string model_text;
  std::string origin;                                   // one line for the log
  std::optional<env::RunningMeanStd::State> obs_stats;  // the pretraining data's, for a known body
};

// From a pretraining checkpoint: the backbone and, for a body it has modules for, those; the value
// head re-initialised. Bad input (another kind of checkpoint, a body that does not fit its family's
// padding) is refused by name.
// `set`: the family of a body set in one padded layout (many bodies at once): the checkpoint's
// "unimal" family where it has one, no pretraining statistics.
Start start_from(const FinetuneSettings& s, const env::Morphology& mo, const model::BodyFamily* set = nullptr) {
  if (const std::string why = io::unreadable_reason(s.from); !why.empty()) throw std::invalid_argument("--from: " + why);
  const auto meta = run::RunMetadata::read(s.from);
  const std::string algo = meta.has("odm.algo") ? meta.text("odm.algo") : "(none)";
  if (algo != "pretrain")
    throw std::invalid_argument("--from: " + s.from + " is a checkpoint of odm.algo '" + printable(algo) +
                                "', not of odm pretrain" + (algo == "finetune" ? " (continue a finetuning run with --resume)" : ""));
  const PretrainSettings p =
      resolve_pretrain_settings(parse_pretrain_config(meta.text("odm.pretrain.settings"), s.from, ""), "", {});
  std::vector<model::BodyFamily> families;
  {
    std::istringstream in(meta.text("odm.pretrain.families"));
    for (std::string line; std::getline(in, line);) families.push_back(family_from_text(line, s.from));
  }
  Start st;
  st.model_text = model_text(p);
  // The body's family in the checkpoint: by its pretraining bodies (name or env), else Unimal's.
  std::string family;
  Index stats_index = -1;
  if (!set) {
    std::istringstream in(meta.text("odm.pretrain.bodies"));
    Index i = 0;
    for (std::string line; std::getline(in, line); ++i) {
      const auto t1 = line.find('\t'), t2 = line.rfind('\t');
      if (t1 == std::string::npos || t2 == t1)
        throw io::CheckpointError(s.from + ": metadata 'odm.pretrain.bodies' line '" + printable(line, 60) + "' is not 'body<TAB>family<TAB>env'");
      const std::string name = line.substr(0, t1), fam = line.substr(t1 + 1, t2 - t1 - 1), env = line.substr(t2 + 1);
      if (env == s.body || name == s.body || name == mo.name) family = fam, stats_index = i;
    }
  }
  if (family.empty() && (set || s.body.starts_with(kUnimalPrefix)))
    for (const auto& f : families)
      if (f.name == "unimal") family = "unimal";
  const bool known = !family.empty();
  if (!known && set) family = set->name;
  if (!known && !set) {
    family = body_label(s.body);
    for (char& c : family)
      if (c == '.') c = '_';
  }
  model::BodyFamily fam = set ? *set : model::family_of(mo, family);
  for (const auto& f : families)
    if (f.name == family && (f.joints != fam.joints || f.obs_per_joint != fam.obs_per_joint ||
                             f.act_per_joint != fam.act_per_joint || f.extero != fam.extero))
      throw std::invalid_argument("--body " + s.body + ": its layout is K, n, m, x = " + std::to_string(fam.joints) + ", " +
                                  std::to_string(fam.obs_per_joint) + ", " + std::to_string(fam.act_per_joint) + ", " +
                                  std::to_string(fam.extero) + "; the checkpoint's family '" + f.name + "' pads to " +
                                  family_text(f).substr(f.name.size() + 1) +
                                  (fam.joints > f.joints ? " (more joints than the model's padding)" : ""));
  Model pretrained(p.model, families);
  io::load_checkpoint<float>(s.from, pretrained, io::LoadOptions{.allow_extra = true});
  st.family = fam;
  st.model = std::make_unique<Model>(p.model, std::vector<model::BodyFamily>{fam});
  std::mt19937_64 init(std::uint64_t(s.seed));
  st.model->reset(init);
  std::map<std::string, nn::NamedParam<float>> source;
  for (auto& q : nn::parameters<float>(pretrained)) source.emplace(q.name, q);
  long copied = 0, fresh = 0;
  for (auto& q : nn::parameters<float>(*st.model)) {
    const auto it = source.find(q.name);
    if (it == source.end() || q.name.find(".proj_v.") != std::string::npos) {
      ++fresh;
      continue;
    }
    std::copy_n(it->second.slot->value, q.size(), q.slot->value);
    ++copied;
  }
  st.origin = "from " + s.from + ": " + std::to_string(copied) + " tensors pretrained, " + std::to_string(fresh) +
              " fresh (" + (known ? (set ? "every body of the set uses" : "body '" + s.body + "' keeps") +
                                        " its modules '" + family + "'; the value head"
                                  : (set ? "new family: its modules and the value head" : "new body: its modules and the value head")) + ")";
  if (known && stats_index >= 0) {
    const std::string pre = "odm.pretrain.body." + std::to_string(stats_index);
    const auto mean = io::decode_numbers(meta.entries(), pre + ".obs_mean");
    const auto sd = io::decode_numbers(meta.entries(), pre + ".obs_std");
    if (Index(mean.size()) == mo.flat_obs_size() && sd.size() == mean.size()) {
      env::RunningMeanStd::State state;
      state.mean = Eigen::Map<const Eigen::VectorXd>(mean.data(), Index(mean.size()));
      state.var.resize(Index(sd.size()));
      for (std::size_t j = 0; j < sd.size(); ++j) state.var[Index(j)] = sd[j] > 0 ? sd[j] * sd[j] : 1.0;
      state.count = 1;
      st.obs_stats = state;
    }
  }
  return st;
}

Start start_fresh(const FinetuneSettings& s, const env::Morphology& mo, const model::BodyFamily* set = nullptr) {
  Start st;
  PretrainSettings p;
  find_pretrain_key("model")->read(p, s.model);
  st.model_text = model_text(p);
  std::string family = body_label(s.body);
  for (char& c : family)
    if (c == '.') c = '_';
  st.family = set ? *set : model::family_of(mo, family);
  st.model = std::make_unique<Model>(p.model, std::vector<model::BodyFamily>{st.family});
  std::mt19937_64 init(std::uint64_t(s.seed));
  st.model->reset(init);
  st.origin = "from scratch (wo pretrain), model '" + s.model + "'";
  return st;
}

void freeze_backbone(Model& m) {
  m.visit_backbone([&](const std::string& name, auto&) { nn::freeze(m, name); });
}

// timing.csv: where each iteration's time went: the rollout, and of it the environment's steps
// (physics and the normalising wrappers) and the acting forwards (sampling and the bootstrap
// values included); then the update (epochs x minibatches: forward, backward, clip, AdamW).
// A file of its own, so progress.csv stays equal between a run and its resumed twin.
std::vector<run::Column<rl::IterationStats>> timing_columns() {
  using S = rl::IterationStats;
  return {{"iteration", [](const S& s) { return double(s.iteration); }, run::integer},
          {"total_timesteps", [](const S& s) { return double(s.total_timesteps); }, run::integer},
          {"rollout_seconds", [](const S& s) { return s.rollout_seconds; }},
          {"env_seconds", [](const S& s) { return s.env_seconds; }},
          {"acting_seconds", [](const S& s) { return s.acting_seconds; }},
          {"update_seconds", [](const S& s) { return s.update_seconds; }}};
}

// The run's totals, with each part's share of rollout + update.
void print_time_split(double rollout, double env, double acting, double update) {
  const double total = std::max(rollout + update, 1e-12);
  std::printf("time: rollouts %.2f s (environment %.2f s, acting %.2f s, other %.2f s), updates %.2f s; "
              "shares: environment %.0f%%, acting %.0f%%, updates %.0f%%, other %.0f%%\n",
              rollout, env, acting, rollout - env - acting, update, 100 * env / total, 100 * acting / total,
              100 * update / total, 100 * (rollout - env - acting) / total);
}


// ---- Many bodies at once (--unimal DIR_OR_FILE[,...]; docs/finetuning.md, "Many bodies at once")

constexpr Index kUnimalTokens = 12;  // MetaMorph's MAX_LIMBS: every Unimal body's layout

// The padded layout's exteroception: what the model's family has (a pretraining checkpoint's
// "unimal" family reads the 1410 height-patch values, zeros on flat ground); from scratch none,
// as MetaMorph on flat ground.
bool set_exteroception(const FinetuneSettings& s, const std::optional<run::RunMetadata>& resumed,
                       const std::string& resume) {
  if (resumed) return family_from_text(resumed->text("odm.finetune.family"), resume).extero > 0;
  if (s.from.empty()) return false;
  if (const std::string why = io::unreadable_reason(s.from); !why.empty()) throw std::invalid_argument("--from: " + why);
  const auto meta = run::RunMetadata::read(s.from);
  if (!meta.has("odm.pretrain.families")) return false;  // start_from names what is wrong
  std::istringstream in(meta.text("odm.pretrain.families"));
  for (std::string line; std::getline(in, line);)
    if (const model::BodyFamily f = family_from_text(line, s.from); f.name == "unimal") return f.extero > 0;
  return false;
}

// Each body alone in the training layout, `episodes` deterministic episodes each, through the
// policy of that body (its morphology in the layout); f(body, result) per body.
template <class E, class Stats, class F>
void evaluate_each_body(Model& model, const std::string& family, const std::vector<typename env::MultiBodyEnv<E>::BodySpec>& specs,
                        const std::vector<env::Morphology>& bodies, const TrainingLayout& layout, Stats&& stats,
                        double clip, long episodes, std::uint64_t seed, bool deterministic, F&& f) {
  const Index copies = Index(std::clamp<long>(episodes, 1, 16));
  for (std::size_t b = 0; b < specs.size(); ++b)
    with_body_alone<E>(specs[b], layout, stats, clip, copies, [&](auto& norm) {
      OdmPolicy policy(model, family, norm.morphology(), {bodies[b]});
      rl::WindowedActor<OdmPolicy> agent(policy, copies);
      f(Index(b), rl::evaluate(norm, agent, Index(episodes), seed, deterministic));
    });
}

// body_returns.csv: per iteration, each body's episodes that ended in it.
struct BodyReturnRow {
  long iteration, timesteps, body;
  double mean_return, mean_length;
  long episodes;
};
std::vector<run::Column<BodyReturnRow>> body_return_columns() {
  return {{"iteration", [](const BodyReturnRow& r) { return double(r.iteration); }, run::integer},
          {"total_timesteps", [](const BodyReturnRow& r) { return double(r.timesteps); }, run::integer},
          {"body", [](const BodyReturnRow& r) { return double(r.body); }, run::integer},
          {"return", [](const BodyReturnRow& r) { return r.mean_return; }},
          {"length", [](const BodyReturnRow& r) { return r.mean_length; }},
          {"episodes", [](const BodyReturnRow& r) { return double(r.episodes); }, run::integer}};
}

struct RunFlags {
  std::string label, out, resume;
  bool overwrite = false;
  long stop_after = 0, inject_nan = 0;
  int threads = 1;  // environment threads (the copies step on them)
};

template <class E>
int finetune_bodies(const FinetuneSettings& s, const std::vector<std::string>& names, const RunFlags& flags,
                    const std::optional<run::RunMetadata>& resumed, dist::Communicator& comm) {
  const rl::PpoConfig& config = s.ppo;
  const int ranks = comm.size();
  const bool root = comm.is_root();
  const std::string& resume = flags.resume;
  const std::string& label = flags.label;
  auto specs = specs_of<E>(names);
  const bool extero = set_exteroception(s, resumed, resume);
  const Index local = Index(s.envs / ranks);
  env::MultiBodyEnv<E> raw(specs, local, flags.threads, kUnimalTokens, extero, 0);
  raw.set_first_copy(Index(comm.rank()) * local);
  env::NormalizeObservation<env::MultiBodyEnv<E>> obs(raw, config.normalization_clip, 1e-8, raw.layout().proprioception());
  env::ScaleReward<decltype(obs)> reward(obs, config.gamma, config.normalization_clip);
  if (ranks > 1) obs.set_communicator(&comm), reward.set_communicator(&comm);
  const Index B = raw.bodies();
  const model::BodyFamily fam = model::family_of(raw.layout(), "unimal");
  Start st;
  if (resumed) {
    st.family = family_from_text(resumed->text("odm.finetune.family"), resume);
    if (family_text(st.family) != family_text(fam))
      throw std::invalid_argument("--resume: " + resume + "'s family " + family_text(st.family) +
                                  " does not fit the bodies' layout " + family_text(fam));
    st.model_text = resumed->text("odm.finetune.model");
    st.model = std::make_unique<Model>(model_from_text(st.model_text, resume), std::vector<model::BodyFamily>{st.family});
    st.origin = "resumed from " + resume;
  } else {
    st = s.from.empty() ? start_fresh(s, raw.morphology(), &fam) : start_from(s, raw.morphology(), &fam);
  }
  Model& model = *st.model;
  if (!resumed) nn::init::constant(model.body(st.family.name).log_std, s.log_std_init);
  if (s.freeze == "backbone") freeze_backbone(model);
  std::vector<env::Morphology> bodies;
  for (Index b = 0; b < B; ++b) bodies.push_back(raw.body_morphology(b));
  OdmPolicy policy(model, st.family.name, raw.morphology(), bodies);
  if (config.loss.auxiliary_weight > 0) policy.with_pretraining_loss({s.eta_i, s.eta_p});

  const RankRunFolder dir(flags.out, root, resumed.has_value(), flags.overwrite);
  const std::string ckpt = dir.file("checkpoint.safetensors");
  rl::Ppo ppo(reward, policy, config, std::uint64_t(s.seed), comm);
  double body_mean = std::numeric_limits<double>::quiet_NaN(), bodies_seen = 0;  // this iteration's row
  const std::vector<run::Column<PpoRow>> extra = {
      {"train/pretrain_loss", [](const PpoRow& r) { return r.ppo.auxiliary_loss; }},
      {"rollout/body_mean_return", [&](const PpoRow&) { return body_mean; }},
      {"rollout/bodies_seen", [&](const PpoRow&) { return bodies_seen; }, run::integer}};
  run::ProgressLog<PpoRow> log(dir.file("progress.csv"), ppo_row_columns(extra));
  run::ProgressLog<rl::IterationStats> timing(dir.file("timing.csv"), timing_columns());
  run::ProgressLog<BodyEpisodeRow> episodes(dir.file("episodes.csv"), body_episode_columns());
  run::ProgressLog<BodyReturnRow> body_returns(dir.file("body_returns.csv"), body_return_columns());
  run::ProgressLog<BodyEpisodeRow> evaluations(dir.file("evaluations.csv"), body_episode_columns("episode"));
  const std::string text = settings_text(s);
  std::string names_text;
  for (const auto& n : names) names_text += (names_text.empty() ? "" : "\n") + n;
  PerBodyReturns per_body(B);
  auto save = [&](const std::string& path) {  // every rank calls it: it gathers their states
    const std::vector<std::string> states = comm.gather(run::save_run_state(ppo, reward));
    if (!root) return;
    std::ostringstream rng;
    rng << ppo.rng();
    io::Metadata m = {{"odm.algo", "finetune"},
                      {"odm.body", s.body},
                      {"odm.bodies", names_text},
                      {"odm.preset", label},
                      {"odm.finetune.settings", text},
                      {"odm.finetune.model", st.model_text},
                      {"odm.finetune.family", family_text(st.family)},
                      {"odm.finetune.obs_stats", "running"},
                      {"odm.finetune.body_returns", per_body.text()},
                      {"odm.seed", std::to_string(s.seed)},
                      {"odm.iteration", std::to_string(ppo.iteration())},
                      {"odm.timesteps", std::to_string(ppo.timesteps())},
                      {"odm.n_updates", std::to_string(ppo.stats().n_updates)},
                      {"odm.rng", rng.str()}};
    m.merge(run::normaliser_entries("odm.obs_norm", obs.state()));
    m.merge(run::normaliser_entries("odm.reward_norm", reward.state()));
    for (int r = 0; r < ranks; ++r)
      if (!states[std::size_t(r)].empty()) m.emplace(run::run_state_key(r), states[std::size_t(r)]);
    if (ranks > 1) m.emplace("odm.ranks", std::to_string(ranks));
    io::save_checkpoint<float>(path, policy, ppo.optimizer(), m);
  };
  if (resumed) {
    io::load_checkpoint<float>(resume, policy, ppo.optimizer());
    obs.load_state(resumed->normaliser("odm.obs_norm", raw.layout().proprioception()));
    reward.load_state(resumed->normaliser("odm.reward_norm", 1));
    if (!run::restore_run_state(*resumed, ppo, reward, run::run_state_key(comm.rank())))
      throw io::CheckpointError(resume + ": no run state in it to continue from");
    if (root) {
      log.resume(double(ppo.iteration()));
      timing.resume(double(ppo.iteration()));
      episodes.resume(double(ppo.iteration()));
      body_returns.resume(double(ppo.iteration()));
      evaluations.resume(double(ppo.iteration()));
    }
    per_body.read(resumed->text("odm.finetune.body_returns"), resume);
    std::printf("resumed %s at step %ld: run state restored, continues exactly\n", resume.c_str(), ppo.timesteps());
  } else if (root) {
    log.start(), timing.start(), episodes.start(), body_returns.start(), evaluations.start();
  }
  if (root) io::write_file_atomically(dir.file("settings.txt"), text);
  if (root) io::write_file_atomically(dir.file("bodies.csv"), bodies_csv(names));
  const long first = ppo.timesteps(), per = s.envs * long(config.steps_per_env);
  const long iterations = s.steps > first ? (s.steps - first + per - 1) / per : 0;
  const env::PaddedLayout& l = raw.layout();
  std::printf("odm finetune: %ld bodies at once (%s), layout K %ld x n %ld, m %ld, x %ld; %ld copies, preset '%s', seed %ld -> %s\n",
              long(B), s.body.c_str(), long(l.tokens), long(l.features), long(l.slots), long(l.extero), s.envs,
              label.c_str(), s.seed, flags.out.c_str());
  std::printf("model: %s; family '%s' (K %ld, n %ld, m %ld, x %ld); %ld parameters, %ld trained (freeze %s)\n",
              st.model_text.substr(8, st.model_text.find('\n') - 8).c_str(), st.family.name.c_str(),
              long(st.family.joints), long(st.family.obs_per_joint), long(st.family.act_per_joint),
              long(st.family.extero), long(nn::count_parameters(policy)),
              long(nn::count_trainable_parameters(policy)), s.freeze.c_str());
  std::printf("start: %s\n", st.origin.c_str());
  if (ranks > 1)
    std::printf("data parallel: %d ranks x %ld copies, %d shards, %zu bytes per gradient collective\n", ranks,
                long(local), config.shards, ppo.allreduce_bytes());
  std::printf("loss: %g L_PPO + %g L_pretrain (eta_i %g, eta_p %g); proprioception normalised by running statistics\n",
              config.loss.ppo_weight, config.loss.auxiliary_weight, s.eta_i, s.eta_p);
  std::printf("budget: --steps %ld -> %ld iterations of %ld (%ld copies x %ld steps)%s\n", s.steps, iterations, per,
              s.envs, long(config.steps_per_env), first > 0 ? (", from step " + std::to_string(first)).c_str() : "");

  // Deterministic evaluation of every body alone, the training normaliser's statistics frozen in.
  const TrainingLayout layout{l.tokens, l.slots, extero};
  long evaluation_count = resumed && s.eval_episodes > 0 ? 1 : 0;
  for (double v : log.column("eval/mean_reward")) evaluation_count += std::isfinite(v) ? 1 : 0;
  std::vector<rl::EvaluationResult> last_eval(static_cast<std::size_t>(B));
  auto evaluate = [&](long iteration, long timesteps) {
    const std::uint64_t seed = std::uint64_t(s.seed + 1'000'003 + evaluation_count++ * 7919);
    const auto stats = [&](Index) { return obs.state(); };
    double sum = 0, length = 0;
    evaluate_each_body<E>(model, st.family.name, specs, bodies, layout, stats, config.normalization_clip,
                          s.eval_episodes, seed, true, [&](Index b, const rl::EvaluationResult& r) {
                            for (std::size_t k = 0; k < r.returns.size(); ++k)
                              evaluations.append({iteration, timesteps, long(k), long(b), r.returns[k], long(r.lengths[k])});
                            last_eval[std::size_t(b)] = r;
                            sum += r.mean_return, length += r.mean_length;
                          });
    return std::pair{sum / double(B), length / double(B)};
  };
  auto print_evaluation = [&](long at) {
    double sum = 0;
    for (Index b = 0; b < B; ++b) {
      const rl::EvaluationResult& r = last_eval[std::size_t(b)];
      sum += r.mean_return;
      std::printf("  body %ld %s: return %.3f +- %.3f, length %.1f\n", long(b), body_label(names[std::size_t(b)]).c_str(),
                  r.mean_return, r.std_return, r.mean_length);
    }
    std::printf("evaluation at step %ld (%ld episodes a body, deterministic): mean over %ld bodies %.3f\n", at,
                s.eval_episodes, long(B), sum / double(B));
  };
  if (root && !resumed && s.eval_episodes > 0) {
    evaluate(0, 0);
    print_evaluation(0);
  }

  run::StopSignal stop;
  io::Progress progress(std::max(iterations * per, 1L), "finetune", 1.0);
  long next_checkpoint = (first / s.checkpoint_every + 1) * s.checkpoint_every;
  long next_eval = s.eval_every > 0 ? (first / s.eval_every + 1) * s.eval_every : std::numeric_limits<long>::max();
  double rollout_seconds = 0, update_seconds = 0, env_seconds = 0, acting_seconds = 0;
  bool evaluated_last = false;
  std::vector<env::BodyEpisode> finished;
  finished.reserve(std::size_t(4 * s.envs));
  std::string mine;
  std::vector<double> sum_return(static_cast<std::size_t>(B)), sum_length(static_cast<std::size_t>(B));
  std::vector<long> count(static_cast<std::size_t>(B));
  try {
    ppo.learn(s.steps, [&](const rl::IterationStats& stats) {
      finished.clear();
      raw.take_episodes(finished);
      if (ranks > 1) gather_body_episodes(comm, finished, Index(comm.rank()) * local, mine);
      std::fill(sum_return.begin(), sum_return.end(), 0.0), std::fill(sum_length.begin(), sum_length.end(), 0.0);
      std::fill(count.begin(), count.end(), 0L);
      for (const auto& e : finished) {
        per_body.add(e.body, e.episode_return);
        if (root) episodes.append({stats.iteration, stats.total_timesteps, long(e.copy), long(e.body), e.episode_return, long(e.length)});
        sum_return[std::size_t(e.body)] += e.episode_return, sum_length[std::size_t(e.body)] += double(e.length);
        ++count[std::size_t(e.body)];
      }
      if (root)
        for (Index b = 0; b < B; ++b)
          if (count[std::size_t(b)] > 0)
            body_returns.append({stats.iteration, stats.total_timesteps, long(b), sum_return[std::size_t(b)] / double(count[std::size_t(b)]),
                                 sum_length[std::size_t(b)] / double(count[std::size_t(b)]), count[std::size_t(b)]});
      long seen = 0;
      std::tie(body_mean, seen) = per_body.mean();
      bodies_seen = double(seen);
      PpoRow row{stats};
      const bool final = stats.total_timesteps >= s.steps;
      evaluated_last = false;
      if (s.eval_episodes > 0 && (stats.total_timesteps >= next_eval || final)) {
        if (root) std::tie(row.eval_return, row.eval_length) = evaluate(stats.iteration, stats.total_timesteps);
        evaluated_last = root;
        if (s.eval_every > 0) next_eval = (stats.total_timesteps / s.eval_every + 1) * s.eval_every;
      }
      progress.update(stats.total_timesteps - first, {{"ep_rew_mean", stats.ep_rew_mean},
                                                      {"body_mean", body_mean},
                                                      {"eval", row.eval_return}});
      if (root) log.append(row), timing.append(stats);
      rollout_seconds += stats.rollout_seconds, update_seconds += stats.update_seconds;
      env_seconds += stats.env_seconds, acting_seconds += stats.acting_seconds;
      if (flags.inject_nan > 0 && stats.iteration == flags.inject_nan) {
        auto& p = ppo.optimizer().params()[0];
        std::fprintf(stderr, "odm finetune: --debug-inject-nan: parameter '%s' set to NaN after iteration %ld\n",
                     p.name.c_str(), stats.iteration);
        p.slot->value[0] = std::numeric_limits<float>::quiet_NaN();
      }
      if (flags.stop_after > 0 && stats.iteration == flags.stop_after) run::StopSignal::request(SIGINT);
      double stopping = stop.requested() ? 1 : 0;  // a signal to any rank stops them all
      if (ranks > 1) comm.sum(std::span<double>(&stopping, 1));
      if (stats.total_timesteps >= next_checkpoint || stopping > 0) {
        if (root) log.sync(), timing.sync(), episodes.sync(), body_returns.sync(), evaluations.sync();
        save(ckpt);
        next_checkpoint = (stats.total_timesteps / s.checkpoint_every + 1) * s.checkpoint_every;
      }
      return stopping == 0;
    });
    save(ckpt);
    if (root)
      write_learning_curve(log, dir.file("learning_curve.svg"),
                           "ODM finetuning on " + std::to_string(B) + " bodies at once, " + label + " (seed " +
                               std::to_string(s.seed) + ")",
                           s.eval_episodes);
  } catch (const std::exception& e) {  // a fault: the last good checkpoint stays as it was
    const std::string why = std::string("odm finetune: stopped: ") + e.what() + "\nthe last good checkpoint is " +
                            (std::filesystem::exists(ckpt) ? ckpt : "(none yet)");
    if (ranks > 1) comm.abort(why);
    std::fprintf(stderr, "%s\n", why.c_str());
    return 1;
  }
  if (stop.requested()) {
    std::printf("stopped by %s: interrupted at step %ld; continue with --resume %s\n", stop.name(), ppo.timesteps(),
                ckpt.c_str());
    return 128 + stop.signal();
  }
  std::printf("done at step %ld: ep_rew_mean %.3f, body mean %.3f over %ld bodies; wrote %s, progress.csv, body_returns.csv\n",
              ppo.timesteps(), ppo.stats().ep_rew_mean, per_body.mean().first, per_body.mean().second, ckpt.c_str());
  if (evaluated_last) print_evaluation(ppo.timesteps());
  print_time_split(rollout_seconds, env_seconds, acting_seconds, update_seconds);
  return 0;
}

// odm eval of a many-body finetuning checkpoint: each body (or the one --body names) alone.
int evaluate_finetuned_bodies(const run::RunMetadata& meta, const std::string& checkpoint, const std::string& body,
                              long episodes, long seed, bool stochastic, bool json) {
  const FinetuneSettings s = settings_from_text(meta.text("odm.finetune.settings"), checkpoint);
  const model::BodyFamily family = family_from_text(meta.text("odm.finetune.family"), checkpoint);
  Model model(model_from_text(meta.text("odm.finetune.model"), checkpoint), {family});
  io::load_checkpoint<float>(checkpoint, model, io::LoadOptions{.allow_extra = true});
  std::vector<std::string> all, names;
  {
    std::istringstream in(meta.text("odm.bodies"));
    for (std::string line; std::getline(in, line);) all.push_back(line);
  }
  for (const auto& b : all)
    if (body.empty() || b == body || body_label(b) == body) names.push_back(b);
  if (names.empty())
    throw std::invalid_argument("--body: the checkpoint has no body '" + printable(body) + "' (it has " +
                                std::to_string(all.size()) + ", listed in its run's bodies.csv)");
  return with_body(names.front(), [&]<class E>(const Body<E>&) -> int {
    auto specs = specs_of<E>(names);
    // the training layout: K, m as every Unimal body's, x as the family's
    env::MultiBodyEnv<E> probe(specs, 1, 1, kUnimalTokens, family.extero > 0, family.act_per_joint);
    std::vector<env::Morphology> bodies;
    for (Index b = 0; b < probe.bodies(); ++b) bodies.push_back(probe.body_morphology(b));
    const TrainingLayout layout{kUnimalTokens, family.act_per_joint, family.extero > 0};
    const auto stats = [&](Index columns) { return meta.normaliser("odm.obs_norm", columns); };
    double sum = 0;
    evaluate_each_body<E>(model, family.name, specs, bodies, layout, stats, s.ppo.normalization_clip, episodes,
                          std::uint64_t(seed), !stochastic, [&](Index b, const rl::EvaluationResult& r) {
                            sum += r.mean_return;
                            const std::string name = body_label(names[std::size_t(b)]);
                            if (json)
                              std::printf("{\"algo\": \"finetune\", \"body\": %s, \"episodes\": %ld, \"mode\": \"%s\", "
                                          "\"seed\": %ld, \"mean_return\": %s, \"std_return\": %s, \"mean_length\": %s}\n",
                                          json_string(name).c_str(), long(r.episodes), stochastic ? "stochastic" : "deterministic",
                                          seed, json_number(r.mean_return).c_str(), json_number(r.std_return).c_str(),
                                          json_number(r.mean_length).c_str());
                            else
                              std::printf("finetuned ODM (%s) on %s, %ld episodes (%s): return %.3f +- %.3f, length %.1f +- %.1f\n",
                                          meta.text("odm.preset").c_str(), name.c_str(), long(r.episodes),
                                          stochastic ? "stochastic" : "deterministic", r.mean_return, r.std_return,
                                          r.mean_length, r.std_length);
                          });
    if (!json && names.size() > 1) std::printf("mean over %zu bodies: return %.3f\n", names.size(), sum / double(names.size()));
    return 0;
  });
}

}  // namespace

bool is_finetune_checkpoint(const std::string& path) {
  if (!io::unreadable_reason(path).empty()) return false;
  const auto m = run::RunMetadata::read(path);
  return m.has("odm.algo") && m.text("odm.algo") == "finetune";
}

int finetune(int argc, char** argv, dist::Communicator& comm) {
  const int ranks = comm.size();
  const bool root = comm.is_root();
  if (!root && std::freopen("/dev/null", "w", stdout) == nullptr)  // rank 0 alone prints and writes
    throw IoError("cannot silence rank " + std::to_string(comm.rank()) + "'s output");
  Cli cli(argc, argv, help_text());
  const std::string out_flag = cli.text("out", "");
  const std::string resume = cli.text("resume", "");
  const bool overwrite = cli.on("overwrite");
  const std::string preset_flag = cli.text("preset", "");
  const std::string from_flag = cli.text("from", "");
  const std::string body_flag = cli.text("body", ""), unimal = cli.text("unimal", ""), task = cli.text("task", "flat");
  const long threads = cli.integer("threads", 1, 1, 1024);
  const bool list_settings = cli.on("list-settings", "print the settings and exit");
  const long stop_after = cli.integer("debug-stop-after", 0, 0, 1L << 40);  // tests: a Ctrl-C after that iteration
  const long inject_nan = cli.integer("debug-inject-nan", 0, 0, 1L << 40);  // tests: the fault path
  std::vector<std::pair<const Key*, std::string>> flags;
  for (const auto& k : keys()) {
    std::string dashed = k.name;
    for (char& c : dashed)
      if (c == '_') c = '-';
    for (const std::string& n : dashed == k.name ? std::vector<std::string>{k.name} : std::vector<std::string>{k.name, dashed})
      if (cli.given(n)) flags.push_back({&k, cli.text(n, "")});
  }
  if (!cli.finish()) return 0;
  kernels::set_num_threads(int(threads));

  FinetuneSettings s;
  std::optional<run::RunMetadata> resumed;
  std::vector<std::string> bodies;  // many bodies at once: --unimal DIR_OR_FILE[,...]
  std::error_code ec;
  if (!resume.empty()) {
    if (const std::string why = io::unreadable_reason(resume); !why.empty()) throw std::invalid_argument("--resume: " + why);
    resumed = run::RunMetadata::read(resume);
    if (!resumed->has("odm.algo") || resumed->text("odm.algo") != "finetune")
      throw std::invalid_argument("--resume: " + resume + " is not a finetuning checkpoint");
    refuse_other_rank_count(*resumed, resume, ranks);
    if (!flags.empty() || !preset_flag.empty() || !from_flag.empty() || !body_flag.empty() || !unimal.empty())
      throw std::invalid_argument("--resume continues the run with its own settings (stored in " + resume +
                                  "); drop --preset, --from, --body and the settings");
    s = settings_from_text(resumed->text("odm.finetune.settings"), resume);
    if (resumed->has("odm.bodies")) {
      std::istringstream in(resumed->text("odm.bodies"));
      for (std::string line; std::getline(in, line);) bodies.push_back(line);
    }
  } else {
    s = finetune_preset(preset_flag.empty() ? "tuned" : preset_flag);
    if (!unimal.empty() && (std::filesystem::is_directory(unimal, ec) || unimal.find(',') != std::string::npos)) {
      if (!body_flag.empty()) throw std::invalid_argument("--body and a --unimal set do not go together");
      if (task != "flat") throw std::invalid_argument("--task: a set of Unimal bodies trains on flat ground only here");
      UnimalSet set = unimal_set(unimal);
      bodies = std::move(set.bodies);
      s.body = set.label;
    } else {
      s.body = body_name(body_flag, unimal, task);
    }
    if (!from_flag.empty()) s.from = std::filesystem::absolute(from_flag).lexically_normal().string();
    for (const auto& [k, v] : flags) k->read(s, v);
    if (s.from.empty() && s.freeze == "backbone")
      throw std::invalid_argument("--freeze backbone: a model from scratch has no pretrained backbone to keep (give --from)");
    const bool shards_given = std::any_of(flags.begin(), flags.end(), [](const auto& f) { return f.first->name == "shards"; });
    if (ranks > 1 && !shards_given) s.ppo.shards = ranks;  // one shard per rank unless asked otherwise
  }
  s.ppo.preset_name = s.preset;
  s.ppo.validate();
  if (list_settings) {
    std::fputs(settings_text(s).c_str(), stdout);
    return 0;
  }
  const std::string out = !out_flag.empty() ? out_flag : "runs/finetune-" + body_label(s.body);
  const std::string label = s.preset + (s.from.empty() ? " (wo pretrain)" : " (pretrained)");
  if (s.envs % ranks != 0)
    throw std::invalid_argument("--envs " + std::to_string(s.envs) + " does not split over " + std::to_string(ranks) +
                                " ranks (each rank steps envs / ranks copies)");

  if (!bodies.empty()) {
    const RunFlags run_flags{label, out, resume, overwrite, stop_after, inject_nan, int(threads)};
    return with_body(bodies.front(), [&]<class E>(const Body<E>&) -> int {
      return finetune_bodies<E>(s, bodies, run_flags, resumed, comm);
    });
  }
  return with_body(s.body, [&]<class E>(const Body<E>& b) -> int {
    const rl::PpoConfig& config = s.ppo;
    NormalizedEnvs<E> envs(b, Index(s.envs / ranks), 1, config.gamma, config.normalization_clip);
    if (ranks > 1) envs.obs.set_communicator(&comm), envs.reward.set_communicator(&comm);
    const env::Morphology& mo = envs.raw.morphology();
    Start st;
    if (resumed) {
      st.family = family_from_text(resumed->text("odm.finetune.family"), resume);
      if (st.family.joints != mo.joints || st.family.obs_per_joint != mo.obs_per_joint ||
          st.family.act_per_joint != mo.act_per_joint || st.family.extero != mo.extero)
        throw std::invalid_argument("--resume: " + resume + "'s family " + family_text(st.family) + " does not fit body '" + s.body + "'");
      st.model_text = resumed->text("odm.finetune.model");
      st.model = std::make_unique<Model>(model_from_text(st.model_text, resume), std::vector<model::BodyFamily>{st.family});
      st.origin = "resumed from " + resume;
    } else {
      st = s.from.empty() ? start_fresh(s, mo) : start_from(s, mo);
    }
    Model& model = *st.model;
    if (!resumed) nn::init::constant(model.body(st.family.name).log_std, s.log_std_init);
    if (s.freeze == "backbone") freeze_backbone(model);
    OdmPolicy policy(model, st.family.name, mo);
    if (config.loss.auxiliary_weight > 0) policy.with_pretraining_loss({s.eta_i, s.eta_p});
    // Observations: a pretrained body sees them normalised as in pretraining (its data's
    // statistics, frozen); any other body's are the running statistics PPO keeps.
    const bool frozen_stats = resumed ? resumed->text("odm.finetune.obs_stats") == "pretraining data" : st.obs_stats.has_value();
    if (st.obs_stats) envs.obs.load_state(*st.obs_stats);
    if (frozen_stats) envs.obs.set_training(false);

    // After the body and the model: bad input fails before files appear. Rank 0 alone writes.
    const RankRunFolder dir(out, root, resumed.has_value(), overwrite);
    const std::string ckpt = dir.file("checkpoint.safetensors");

    auto run = [&](auto& venv) -> int {
      rl::Ppo ppo(venv, policy, config, std::uint64_t(s.seed), comm);
      const std::vector<run::Column<PpoRow>> extra = {
          {"train/pretrain_loss", [](const PpoRow& r) { return r.ppo.auxiliary_loss; }}};
      run::ProgressLog<PpoRow> log(dir.file("progress.csv"), ppo_row_columns(extra));
      run::ProgressLog<rl::IterationStats> timing(dir.file("timing.csv"), timing_columns());
      run::ProgressLog<EpisodeRow> episodes(dir.file("episodes.csv"), episode_columns("copy"));
      run::ProgressLog<EpisodeRow> evaluations(dir.file("evaluations.csv"), episode_columns("episode"));
      const std::string text = settings_text(s);
      auto save = [&](const std::string& path) {  // every rank calls it: it gathers their states
        const std::vector<std::string> states = comm.gather(run::save_run_state(ppo, venv));
        if (!root) return;
        std::ostringstream rng;
        rng << ppo.rng();
        io::Metadata m = {{"odm.algo", "finetune"},
                          {"odm.body", s.body},
                          {"odm.preset", label},
                          {"odm.finetune.settings", text},
                          {"odm.finetune.model", st.model_text},
                          {"odm.finetune.family", family_text(st.family)},
                          {"odm.finetune.obs_stats", frozen_stats ? "pretraining data" : "running"},
                          {"odm.seed", std::to_string(s.seed)},
                          {"odm.iteration", std::to_string(ppo.iteration())},
                          {"odm.timesteps", std::to_string(ppo.timesteps())},
                          {"odm.n_updates", std::to_string(ppo.stats().n_updates)},
                          {"odm.rng", rng.str()}};
        m.merge(run::normaliser_entries("odm.obs_norm", envs.obs.state()));
        m.merge(run::normaliser_entries("odm.reward_norm", envs.reward.state()));
        for (int r = 0; r < ranks; ++r)
          if (!states[std::size_t(r)].empty()) m.emplace(run::run_state_key(r), states[std::size_t(r)]);
        if (ranks > 1) m.emplace("odm.ranks", std::to_string(ranks));
        io::save_checkpoint<float>(path, policy, ppo.optimizer(), m);
      };
      if (resumed) {
        io::load_checkpoint<float>(resume, policy, ppo.optimizer());
        envs.obs.load_state(resumed->normaliser("odm.obs_norm", mo.flat_obs_size()));
        envs.reward.load_state(resumed->normaliser("odm.reward_norm", 1));
        if (!run::restore_run_state(*resumed, ppo, venv, run::run_state_key(comm.rank())))
          throw io::CheckpointError(resume + ": no run state in it to continue from");
        if (root) {
          log.resume(double(ppo.iteration()));
          timing.resume(double(ppo.iteration()));
          episodes.resume(double(ppo.iteration()));
          evaluations.resume(double(ppo.iteration()));
        }
        std::printf("resumed %s at step %ld: run state restored, continues exactly\n", resume.c_str(), ppo.timesteps());
      } else if (root) {
        log.start(), timing.start(), episodes.start(), evaluations.start();
      }
      if (root) io::write_file_atomically(dir.file("settings.txt"), text);
      const long first = ppo.timesteps(), per = s.envs * long(config.steps_per_env);
      const long iterations = s.steps > first ? (s.steps - first + per - 1) / per : 0;
      std::printf("odm finetune: body %s, %ld copies, preset '%s', seed %ld -> %s\n", s.body.c_str(), s.envs,
                  label.c_str(), s.seed, out.c_str());
      std::printf("model: %s; family '%s' (K %ld, n %ld, m %ld, x %ld); %ld parameters, %ld trained (freeze %s)\n",
                  st.model_text.substr(8, st.model_text.find('\n') - 8).c_str(), st.family.name.c_str(),
                  long(st.family.joints), long(st.family.obs_per_joint), long(st.family.act_per_joint),
                  long(st.family.extero), long(nn::count_parameters(policy)),
                  long(nn::count_trainable_parameters(policy)), s.freeze.c_str());
      std::printf("start: %s\n", st.origin.c_str());
      if (ranks > 1)
        std::printf("data parallel: %d ranks x %ld copies, %d shards, %zu bytes per gradient collective\n", ranks,
                    s.envs / ranks, config.shards, ppo.allreduce_bytes());
      std::printf("loss: %g L_PPO + %g L_pretrain (eta_i %g, eta_p %g); observations normalised by %s\n",
                  config.loss.ppo_weight, config.loss.auxiliary_weight, s.eta_i, s.eta_p,
                  frozen_stats ? "the pretraining data's statistics (frozen)" : "running statistics");
      std::printf("budget: --steps %ld -> %ld iterations of %ld (%ld copies x %ld steps)%s\n", s.steps, iterations, per,
                  s.envs, long(config.steps_per_env), first > 0 ? (", from step " + std::to_string(first)).c_str() : "");

      // Deterministic evaluation on copies of its own, the training normaliser's statistics frozen in.
      const Index eval_copies = Index(std::clamp<long>(s.eval_episodes, 1, 16));
      NormalizedEnvs<E> eval_envs(b, eval_copies, 1, config.gamma, config.normalization_clip);
      eval_envs.obs.set_training(false);
      rl::WindowedActor<OdmPolicy> eval_agent(policy, eval_copies);
      long evaluation_count = resumed && s.eval_episodes > 0 ? 1 : 0;  // the start's evaluation
      for (double v : log.column("eval/mean_reward")) evaluation_count += std::isfinite(v) ? 1 : 0;
      auto evaluate = [&](long iteration, long timesteps) {
        const std::uint64_t seed = std::uint64_t(s.seed + 1'000'003 + evaluation_count++ * 7919);
        eval_envs.obs.load_state(envs.obs.state());
        const rl::EvaluationResult r = rl::evaluate(eval_envs.obs, eval_agent, Index(s.eval_episodes), seed, true);
        for (std::size_t k = 0; k < r.returns.size(); ++k)
          evaluations.append({iteration, timesteps, long(k), r.returns[k], long(r.lengths[k])});
        return r;
      };
      if (root && !resumed && s.eval_episodes > 0) {  // the start: the pretrained (or fresh) model before any update
        const rl::EvaluationResult r = evaluate(0, 0);
        std::printf("evaluation at step 0 (%ld episodes, deterministic): return %.3f +- %.3f, length %.1f\n",
                    s.eval_episodes, r.mean_return, r.std_return, r.mean_length);
      }

      run::StopSignal stop;
      io::Progress progress(std::max(iterations * per, 1L), "finetune", 1.0);
      long next_checkpoint = (first / s.checkpoint_every + 1) * s.checkpoint_every;
      long next_eval = s.eval_every > 0 ? (first / s.eval_every + 1) * s.eval_every : std::numeric_limits<long>::max();
      double rollout_seconds = 0, update_seconds = 0, env_seconds = 0, acting_seconds = 0;
      rl::EvaluationResult last_eval;
      try {
        ppo.learn(s.steps, [&](const rl::IterationStats& stats) {
          PpoRow row{stats};
          if (root)  // every rank's episodes (Ppo gathers them)
            for (const auto& e : ppo.finished_episodes())
              episodes.append({stats.iteration, e.timesteps, long(e.copy), e.episode_return, e.length});
          const bool final = stats.total_timesteps >= s.steps;
          if (s.eval_episodes > 0 && (stats.total_timesteps >= next_eval || final)) {
            if (root) {  // rank 0 evaluates; nothing of training depends on it
              last_eval = evaluate(stats.iteration, stats.total_timesteps);
              row.eval_return = last_eval.mean_return, row.eval_length = last_eval.mean_length;
            }
            if (s.eval_every > 0) next_eval = (stats.total_timesteps / s.eval_every + 1) * s.eval_every;
          }
          progress.update(stats.total_timesteps - first, {{"ep_rew_mean", stats.ep_rew_mean},
                                                          {"ep_len", stats.ep_len_mean},
                                                          {"eval", row.eval_return}});
          if (root) log.append(row), timing.append(stats);
          rollout_seconds += stats.rollout_seconds, update_seconds += stats.update_seconds;
      env_seconds += stats.env_seconds, acting_seconds += stats.acting_seconds;
          if (inject_nan > 0 && stats.iteration == inject_nan) {
            auto& p = ppo.optimizer().params()[0];
            std::fprintf(stderr, "odm finetune: --debug-inject-nan: parameter '%s' set to NaN after iteration %ld\n",
                         p.name.c_str(), stats.iteration);
            p.slot->value[0] = std::numeric_limits<float>::quiet_NaN();
          }
          if (stop_after > 0 && stats.iteration == stop_after) run::StopSignal::request(SIGINT);
          double stopping = stop.requested() ? 1 : 0;  // a signal to any rank stops them all
          if (ranks > 1) comm.sum(std::span<double>(&stopping, 1));
          if (stats.total_timesteps >= next_checkpoint || stopping > 0) {
            if (root) log.sync(), timing.sync();
            save(ckpt);
            next_checkpoint = (stats.total_timesteps / s.checkpoint_every + 1) * s.checkpoint_every;
          }
          return stopping == 0;
        });
        save(ckpt);
        if (root)
          write_learning_curve(log, dir.file("learning_curve.svg"),
                             "ODM finetuning on " + body_label(s.body) + ", " + label + " (seed " + std::to_string(s.seed) + ")",
                             s.eval_episodes);
      } catch (const std::exception& e) {  // a fault: the last good checkpoint stays as it was
        const std::string why = std::string("odm finetune: stopped: ") + e.what() + "\nthe last good checkpoint is " +
                                (std::filesystem::exists(ckpt) ? ckpt : "(none yet)");
        if (ranks > 1) comm.abort(why);  // the other ranks may wait in a collective: end them all
        std::fprintf(stderr, "%s\n", why.c_str());
        return 1;
      }
      if (stop.requested()) {
        std::printf("stopped by %s: interrupted at step %ld; continue with --resume %s\n", stop.name(), ppo.timesteps(),
                    ckpt.c_str());
        return 128 + stop.signal();
      }
      std::printf("done at step %ld: ep_rew_mean %.3f; wrote %s, progress.csv, learning_curve.svg\n", ppo.timesteps(),
                  ppo.stats().ep_rew_mean, ckpt.c_str());
      if (s.eval_episodes > 0 && last_eval.episodes > 0)
        std::printf("evaluation at step %ld (%ld episodes, deterministic): return %.3f +- %.3f, length %.1f\n",
                    ppo.timesteps(), long(last_eval.episodes), last_eval.mean_return, last_eval.std_return,
                    last_eval.mean_length);
      print_time_split(rollout_seconds, env_seconds, acting_seconds, update_seconds);
      return 0;
    };
    if (config.normalize_observations && config.normalize_rewards) return run(envs.reward);
    if (config.normalize_observations) return run(envs.obs);
    throw std::invalid_argument("odm finetune normalises observations and rewards (both presets do)");
  });
}

int evaluate_finetuned(const std::string& checkpoint, const std::string& body, long episodes, long seed, long copies,
                       bool stochastic, bool json) {
  const auto meta = run::RunMetadata::read(checkpoint);
  if (meta.has("odm.bodies")) return evaluate_finetuned_bodies(meta, checkpoint, body, episodes, seed, stochastic, json);
  const FinetuneSettings s = settings_from_text(meta.text("odm.finetune.settings"), checkpoint);
  if (!body.empty() && body != s.body)
    throw std::invalid_argument("--body: the checkpoint was finetuned on '" + printable(s.body) + "', not '" + body + "'");
  const model::BodyFamily family = family_from_text(meta.text("odm.finetune.family"), checkpoint);
  Model model(model_from_text(meta.text("odm.finetune.model"), checkpoint), {family});
  io::load_checkpoint<float>(checkpoint, model, io::LoadOptions{.allow_extra = true});
  return with_body(s.body, [&]<class E>(const Body<E>& b) -> int {
    NormalizedEnvs<E> envs(b, Index(copies), 1, s.ppo.gamma, s.ppo.normalization_clip);
    const env::Morphology& mo = envs.raw.morphology();
    envs.obs.load_state(meta.normaliser("odm.obs_norm", mo.flat_obs_size()));
    envs.obs.set_training(false);
    OdmPolicy policy(model, family.name, mo);
    rl::WindowedActor<OdmPolicy> agent(policy, Index(copies));
    const rl::EvaluationResult r = rl::evaluate(envs.obs, agent, Index(episodes), std::uint64_t(seed), !stochastic);
    const char* mode = stochastic ? "stochastic" : "deterministic";
    if (json) {
      std::string returns;
      for (std::size_t k = 0; k < r.returns.size(); ++k) returns += (k ? "," : "") + json_number(r.returns[k]);
      std::printf("{\"algo\": \"finetune\", \"body\": %s, \"checkpoint\": %s, \"preset\": %s, \"episodes\": %ld, "
                  "\"mode\": \"%s\", \"seed\": %ld, \"mean_return\": %s, \"std_return\": %s, \"mean_length\": %s, "
                  "\"returns\": [%s]}\n",
                  json_string(s.body).c_str(), json_string(checkpoint).c_str(), json_string(meta.text("odm.preset")).c_str(),
                  long(r.episodes), mode, seed, json_number(r.mean_return).c_str(), json_number(r.std_return).c_str(),
                  json_number(r.mean_length).c_str(), returns.c_str());
    } else {
      std::printf("finetuned ODM (%s) on %s, %ld episodes (%s): return %.3f +- %.3f, length %.1f +- %.1f\n",
                  meta.text("odm.preset").c_str(), s.body.c_str(), long(r.episodes), mode, r.mean_return, r.std_return,
                  r.mean_length, r.std_length);
    }
    return 0;
  });
}

}  // namespace odm::examples
