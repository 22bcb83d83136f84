// `odm pretrain` and `odm eval` of its checkpoints: the composition of include/odm/pretrain (loss,
// curriculum, trainer loop) with the datasets' files, the run machinery (run directory, progress
// log, checkpoints with the whole run state, stop signal) and the acting path (rl::OdmActorCritic,
// rl::WindowedActor, rl::evaluate). docs/pretraining.md, docs/design/0049.
#include "pretrain_command.hpp"

#include <algorithm>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <limits>
#include <map>
#include <optional>
#include <set>
#include <span>
#include <sstream>

#include "../common/bodies.hpp"
#include "../common/cli.hpp"
#include "eval_command.hpp"
#include "odm/data/episode_split.hpp"
#include "odm/io/checkpoint.hpp"
#include "odm/io/progress.hpp"
#include "odm/io/svg_plot.hpp"
#include "odm/kernels/threads.hpp"
#include "odm/pretrain/pretrainer.hpp"
#include "odm/rl/evaluate.hpp"
#include "odm/rl/odm_actor_critic.hpp"
#include "odm/rl/windowed_actor.hpp"
#include "odm/run/progress_log.hpp"
#include "odm/run/run_checkpoint.hpp"
#include "odm/run/run_directory.hpp"
#include "odm/run/stop_signal.hpp"
#include "job.hpp"
#include "pretrain_settings.hpp"
#ifdef ODM_EXAMPLES_HDF5
#include "odm/data/d4rl_file.hpp"
#endif

namespace odm::examples {
namespace {

using Model = model::OdmModel<float>;

// The datasets of a run, split, with what the model and `odm eval` need to know of them.
struct RunData {
  std::vector<pretrain::PretrainSource> sources;
  std::vector<std::string> envs;             // per dataset: the body `odm eval` plays
  std::vector<model::BodyFamily> families;   // in stage order
  pretrain::CurriculumSpec spec;
};

data::Dataset read_dataset(const std::string& path) {
#ifdef ODM_EXAMPLES_HDF5
  if (const std::string why = io::unreadable_reason(path); !why.empty())
    throw std::invalid_argument("dataset: " + why);
  return data::read_d4rl(path);
#else
  throw std::invalid_argument("dataset " + path + ": this odm was built without HDF5 (libhdf5-dev), "
                              "so it cannot read dataset files");
#endif
}

RunData load_data(const PretrainSettings& s) {
  RunData r;
  r.spec.batch = s.batch;
  r.spec.rotate_every = s.rotate_every;
  r.spec.paper_order = s.paper_order;
  r.spec.expert_first = s.expert_first;
  r.spec.mixed = !s.curriculum;
  for (const auto& st : s.stages) {
    pretrain::StageSpec stage{st.family, {}, st.budget};
    for (const auto& e : st.datasets) {
      data::Dataset d = read_dataset(e.path);
      auto [train, held] = data::split_episodes(d, s.validation_fraction, "dataset " + e.path);
      const model::BodyFamily f = model::family_of(train.body, st.family);
      bool known = false;
      for (const auto& g : r.families)
        if (g.name == f.name) {
          known = true;
          if (g.joints != f.joints || g.obs_per_joint != f.obs_per_joint || g.act_per_joint != f.act_per_joint ||
              g.extero != f.extero)
            throw std::invalid_argument("dataset " + e.path + ": body '" + train.body.name + "' has K, n, m, x = " +
                                        std::to_string(f.joints) + ", " + std::to_string(f.obs_per_joint) + ", " +
                                        std::to_string(f.act_per_joint) + ", " + std::to_string(f.extero) +
                                        "; stage '" + st.family + "' began with " + std::to_string(g.joints) + ", " +
                                        std::to_string(g.obs_per_joint) + ", " + std::to_string(g.act_per_joint) +
                                        ", " + std::to_string(g.extero));
        }
      if (!known) r.families.push_back(f);
      stage.pioneers.push_back({Index(r.sources.size()), e.level, train.steps()});
      r.envs.push_back(e.env.empty() ? train.body.name : e.env);
      r.sources.push_back({st.family, e.level, std::filesystem::path(e.path).filename().string(), std::move(train),
                           std::move(held)});
    }
    r.spec.stages.push_back(stage);
  }
  return r;
}

pretrain::PretrainerConfig trainer_config(const PretrainSettings& s) {
  pretrain::PretrainerConfig c;
  c.loss = {s.eta_i, s.eta_p};
  c.optim.lr = s.lr;
  c.optim.schedule = s.schedule == "cosine" ? pretrain::ScheduleKind::cosine : pretrain::ScheduleKind::constant;
  c.optim.warmup = s.warmup;
  c.optim.min_lr = s.min_lr;
  c.optim.weight_decay = s.weight_decay;
  c.optim.clip_norm = s.clip;
  c.seed = std::uint64_t(s.seed);
  c.validation_batches = s.validation_batches;
  c.shards = Index(s.shards);
  return c;
}

// What eval needs beside the tensors: the families' sizes, each body's family, env and
// observation statistics.
io::Metadata body_metadata(const RunData& r, const pretrain::Pretrainer<float>& t) {
  io::Metadata m;
  std::string families, bodies;
  for (const auto& f : r.families)
    families += f.name + " " + std::to_string(f.joints) + " " + std::to_string(f.obs_per_joint) + " " +
                std::to_string(f.act_per_joint) + " " + std::to_string(f.extero) + "\n";
  std::set<std::string> seen;
  Index i = 0;
  for (std::size_t d = 0; d < r.sources.size(); ++d) {
    const std::string& body = r.sources[d].train.body.name;
    if (!seen.insert(body).second) continue;
    bodies += body + "\t" + r.sources[d].family + "\t" + r.envs[d] + "\n";
    const data::Statistics& st = t.body_statistics(body);
    const std::string p = "odm.pretrain.body." + std::to_string(i++);
    m[p + ".obs_mean"] = io::encode_numbers(std::vector<double>(st.obs_mean.data(), st.obs_mean.data() + st.obs_mean.size()));
    m[p + ".obs_std"] = io::encode_numbers(std::vector<double>(st.obs_std.data(), st.obs_std.data() + st.obs_std.size()));
  }
  m["odm.pretrain.families"] = families;
  m["odm.pretrain.bodies"] = bodies;
  return m;
}

struct Row {
  long batch = 0, samples = 0, stage = 0;
  double lr = 0, loss = 0, imitation = 0, prediction = 0, grad_norm = 0, samples_per_second = 0;
  std::vector<double> action_mse, state_mse;  // per family; NaN where not validated
};
struct ValidationRow {
  long batch = 0, dataset = 0;
  double action_mse = 0, state_mse = 0;
};

std::vector<run::Column<Row>> row_columns(const std::vector<model::BodyFamily>& families) {
  std::vector<run::Column<Row>> c = {
      {"batch", [](const Row& r) { return double(r.batch); }, run::integer},
      {"samples", [](const Row& r) { return double(r.samples); }, run::integer},
      {"stage", [](const Row& r) { return double(r.stage); }, run::integer},
      {"lr", [](const Row& r) { return r.lr; }},
      {"loss", [](const Row& r) { return r.loss; }},
      {"imitation_mse", [](const Row& r) { return r.imitation; }},
      {"prediction_mse", [](const Row& r) { return r.prediction; }},
      {"grad_norm", [](const Row& r) { return r.grad_norm; }},
      {"samples_per_second", [](const Row& r) { return r.samples_per_second; }}};
  for (std::size_t f = 0; f < families.size(); ++f) {
    c.push_back({"val/" + families[f].name + "/action_mse", [f](const Row& r) { return r.action_mse[f]; }});
    c.push_back({"val/" + families[f].name + "/state_mse", [f](const Row& r) { return r.state_mse[f]; }});
  }
  return c;
}
std::vector<run::Column<ValidationRow>> validation_columns() {
  return {{"batch", [](const ValidationRow& r) { return double(r.batch); }, run::integer},
          {"dataset", [](const ValidationRow& r) { return double(r.dataset); }, run::integer},
          {"action_mse", [](const ValidationRow& r) { return r.action_mse; }},
          {"state_mse", [](const ValidationRow& r) { return r.state_mse; }}};
}

void write_plot(const std::string& path, const run::ProgressLog<Row>& log, const RunData& data,
                const pretrain::Curriculum& plan, const std::string& title) {
  io::SvgPlot plot(title, "samples (windows)", "MSE");
  plot.log_y = true;
  const auto xs = log.column("samples"), loss = log.column("loss");
  std::vector<double> lx, ly, lo = {std::numeric_limits<double>::infinity()}, hi = {0};
  for (std::size_t i = 0; i < xs.size(); ++i)
    if (std::isfinite(loss[i]) && loss[i] > 0) lx.push_back(xs[i]), ly.push_back(loss[i]);
  plot.add("training loss", lx, ly);
  for (const auto& f : data.families) {
    const auto v = log.column("val/" + f.name + "/action_mse");
    std::vector<double> vx, vy;
    for (std::size_t i = 0; i < xs.size(); ++i)
      if (std::isfinite(v[i]) && v[i] > 0) vx.push_back(xs[i]), vy.push_back(v[i]);
    if (!vx.empty()) plot.add("validation action MSE, " + f.name, vx, vy);
  }
  // Stage boundaries: a vertical segment each, spanning the curves.
  double ymin = std::numeric_limits<double>::infinity(), ymax = 0;
  for (double y : ly) ymin = std::min(ymin, y), ymax = std::max(ymax, y);
  if (!plan.mixed() && std::isfinite(ymin))
    for (std::size_t s = 1; s < plan.stages().size(); ++s) {
      const double x = double(plan.stages()[s].first_batch * plan.spec().batch);
      plot.add("start of " + plan.stages()[s].family, {x, x}, {ymin, ymax});
    }
  plot.save(path);
}

}  // namespace

bool is_pretrain_checkpoint(const std::string& path) {
  if (!io::unreadable_reason(path).empty()) return false;
  const auto m = run::RunMetadata::read(path);
  return m.has("odm.algo") && m.text("odm.algo") == "pretrain";
}

int pretrain(int argc, char** argv, dist::Communicator& comm) {
  const bool root = comm.is_root();
  const int ranks = comm.size();
  if (!root && std::freopen("/dev/null", "w", stdout) == nullptr)  // rank 0 alone prints and writes
    throw IoError("cannot silence rank " + std::to_string(comm.rank()) + "'s output");
  Cli cli(argc, argv, pretrain_help());
  const std::string config = cli.text("config", "");
  const std::string out = cli.text("out", "runs/pretrain");
  const std::string resume = cli.text("resume", "");
  const bool overwrite = cli.on("overwrite");
  const std::string preset = cli.text("preset", "");
  const bool no_curriculum = cli.on("no-curriculum"), no_prompt = cli.on("no-prompt"),
             no_prediction = cli.on("no-prediction");
  const double budget_scale = cli.real("budget-scale", 1.0, 1e-9, 1e9);
  const long threads = cli.integer("threads", 0, 0, 1024);
  const long stop_after = cli.integer("debug-stop-after", 0, 0, 1L << 40);  // tests: a Ctrl-C there
  const long inject_nan = cli.integer("debug-inject-nan", 0, 0, 1L << 40);  // tests: the fault path
  std::vector<std::pair<std::string, std::string>> flags;
  for (const auto& k : pretrain_keys()) {
    std::string dashed = k.name;
    for (char& c : dashed)
      if (c == '_') c = '-';
    for (const std::string& n : dashed == k.name ? std::vector<std::string>{k.name} : std::vector<std::string>{k.name, dashed})
      if (cli.given(n)) flags.push_back({k.name, cli.text(n, "")});
  }
  if (!cli.finish()) return 0;
  if (threads > 0) kernels::set_num_threads(int(threads));

  PretrainSettings s;
  std::optional<run::RunMetadata> resumed;
  if (!resume.empty()) {
    if (const std::string why = io::unreadable_reason(resume); !why.empty())
      throw std::invalid_argument("--resume: " + why);
    resumed = run::RunMetadata::read(resume);
    if (!resumed->has("odm.algo") || resumed->text("odm.algo") != "pretrain")
      throw std::invalid_argument("--resume: " + resume + " is not a pretraining checkpoint");
    if (!config.empty() || !preset.empty() || !flags.empty() || no_curriculum || no_prompt || no_prediction ||
        budget_scale != 1.0)
      throw std::invalid_argument("--resume continues the run with its own settings (stored in " + resume +
                                  "); drop --config, --preset, the ablation flags and settings");
    s = resolve_pretrain_settings(parse_pretrain_config(resumed->text("odm.pretrain.settings"), resume, ""), "", {});
    refuse_other_rank_count(*resumed, resume, ranks);
  } else {
    if (config.empty()) throw std::invalid_argument("--config: give the run's config file (odm pretrain --help)");
    const std::string text = io::read_text_file(config, "config");
    const std::string base = std::filesystem::path(config).parent_path().string();
    if (no_curriculum) flags.push_back({"curriculum", "false"});
    if (no_prompt) flags.push_back({"prompt", "false"});
    if (no_prediction) flags.push_back({"eta_p", "0"});
    const bool shards_given = std::any_of(flags.begin(), flags.end(), [](const auto& f) { return f.first == "shards"; });
    if (ranks > 1 && !shards_given) flags.push_back({"shards", std::to_string(ranks)});  // one per rank
    s = resolve_pretrain_settings(parse_pretrain_config(text, config, base), preset, flags);
    for (auto& st : s.stages) st.budget.amount *= budget_scale;
    for (auto& st : s.stages)
      for (auto& d : st.datasets) d.path = std::filesystem::absolute(d.path).lexically_normal().string();
  }
  const std::string settings_text = pretrain_settings_text(s);

  RunData data = load_data(s);  // before the run directory: bad data fails before files appear
  Model model(s.model, data.families);
  std::mt19937_64 init(std::uint64_t(s.seed));
  model.reset(init);
  pretrain::Pretrainer<float> trainer(model, data.sources, pretrain::Curriculum(data.spec), trainer_config(s), comm);
  const pretrain::Curriculum& plan = trainer.curriculum();

  const RankRunFolder dir(out, root, resumed.has_value(), overwrite);  // rank 0 alone writes
  const std::string ckpt = dir.file("checkpoint.safetensors");
  run::ProgressLog<Row> log(dir.file("progress.csv"), row_columns(data.families));
  run::ProgressLog<ValidationRow> vlog(dir.file("validation.csv"), validation_columns());
  if (resumed) {
    io::load_checkpoint<float>(resume, model, trainer.optimizer());
    const std::string key = run::run_state_key(comm.rank());
    auto r = io::StateReader::from_text(resumed->text(key), resume + ": " + key);
    trainer.load_state(r);
    r.finish();
    if (root) {
      log.resume(double(trainer.batches_done()));
      vlog.resume(double(trainer.batches_done()));
    }
    std::printf("resumed %s at batch %ld: continues exactly\n", resume.c_str(), trainer.batches_done());
  } else if (root) {
    log.start();
    vlog.start();
  }
  if (root) io::write_file_atomically(dir.file("settings.cfg"), settings_text);

  const io::Metadata bodies = body_metadata(data, trainer);
  auto save = [&](const std::string& path) {  // every rank calls it: it gathers their states
    io::StateWriter w;
    trainer.save_state(w);
    const std::vector<std::string> states = comm.gather(w.text());
    if (!root) return;
    io::Metadata m = bodies;
    m["odm.algo"] = "pretrain";
    m["odm.body"] = data.envs.front();
    m["odm.preset"] = s.preset;
    m["odm.pretrain.settings"] = settings_text;
    m["odm.batch"] = std::to_string(trainer.batches_done());
    for (int r = 0; r < ranks; ++r) m[run::run_state_key(r)] = states[std::size_t(r)];
    if (ranks > 1) m["odm.ranks"] = std::to_string(ranks);
    io::save_checkpoint<float>(path, model, trainer.optimizer(), m);
  };

  const long B = plan.spec().batch, total = plan.total_batches();
  std::printf("odm pretrain: preset '%s' (model %s, %s layout, prompt %s), %zu datasets, %zu stages%s, "
              "%ld batches of %ld windows (%ld samples), seed %ld -> %s\n",
              s.preset.c_str(), s.model_preset.c_str(), std::string(model::layout_name(s.model.layout)).c_str(),
              s.model.prompt ? "on" : "off", data.sources.size(), plan.stages().size(),
              plan.mixed() ? " (mixed: no curriculum)" : "", total, B, total * B, s.seed, out.c_str());
  for (std::size_t i = 0; i < plan.stages().size(); ++i) {
    const auto& st = plan.stages()[i];
    std::string pioneers;
    for (const auto& p : st.pioneers) pioneers += " " + data.sources[std::size_t(p.dataset)].label;
    std::printf("  stage %zu %s: batches %ld..%ld:%s\n", i, st.family.c_str(), st.first_batch,
                st.first_batch + st.batches - 1, pioneers.c_str());
  }
  std::printf("%ld parameters; kernel threads %d\n", long(nn::count_parameters(model)), kernels::num_threads());
  if (s.shards > 1)
    std::printf("data parallel: %ld shards of %ld windows, %d rank(s) x %ld shards, %zu bytes per gradient collective\n",
                s.shards, B / s.shards, ranks, s.shards / ranks, trainer.allreduce_bytes());

  auto family_index = [&](const std::string& f) {
    for (std::size_t i = 0; i < data.families.size(); ++i)
      if (data.families[i].name == f) return i;
    return std::size_t(0);
  };
  run::StopSignal stop;
  const long first = trainer.batches_done();
  io::Progress progress(std::max((total - first) * B, 1L), "pretrain", 1.0, stdout, "samples");
  const long every_ckpt = ((s.checkpoint_every + s.log_every - 1) / s.log_every) * s.log_every;
  long next_ckpt = (first / every_ckpt + 1) * every_ckpt;
  Row acc;
  long in_row = 0;
  auto t0 = std::chrono::steady_clock::now();
  long batches_timed = 0;
  try {
    while (!trainer.finished()) {
      const pretrain::StepResult r = trainer.step();
      ++batches_timed;
      if (inject_nan > 0 && trainer.batches_done() == inject_nan) {
        auto& p = trainer.optimizer().params()[0];
        std::fprintf(stderr, "odm pretrain: --debug-inject-nan: parameter '%s' set to NaN after batch %ld\n",
                     p.name.c_str(), trainer.batches_done());
        p.slot->value[0] = std::numeric_limits<float>::quiet_NaN();
      }
      if (stop_after > 0 && trainer.batches_done() == stop_after) run::StopSignal::request(SIGINT);
      acc.loss += r.loss, acc.imitation += r.imitation, acc.prediction += r.prediction, acc.grad_norm += r.grad_norm;
      ++in_row;
      const long done = trainer.batches_done();
      const bool stage_end = plan.ends_stage(r.batch);
      if (done % s.log_every != 0 && !stage_end && !trainer.finished()) continue;
      // A row: the means since the last row, and validation when due.
      Row row;
      row.batch = done, row.samples = done * B, row.stage = r.stage, row.lr = r.lr;
      row.loss = acc.loss / double(in_row), row.imitation = acc.imitation / double(in_row);
      row.prediction = acc.prediction / double(in_row), row.grad_norm = acc.grad_norm / double(in_row);
      const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      row.samples_per_second = secs > 0 ? double(batches_timed * B) / secs : 0;
      row.action_mse.assign(data.families.size(), std::numeric_limits<double>::quiet_NaN());
      row.state_mse = row.action_mse;
      if (done % s.validate_every == 0 || stage_end || trainer.finished()) {
        const auto scores = trainer.validate();
        std::vector<double> sa(data.families.size(), 0), ss(data.families.size(), 0), n(data.families.size(), 0);
        for (std::size_t d = 0; d < scores.size(); ++d) {
          if (!std::isfinite(scores[d].action_mse)) continue;
          if (root) vlog.append({done, long(d), scores[d].action_mse, scores[d].state_mse});
          const std::size_t f = family_index(data.sources[d].family);
          sa[f] += scores[d].action_mse, ss[f] += scores[d].state_mse, n[f] += 1;
        }
        for (std::size_t f = 0; f < n.size(); ++f)
          if (n[f] > 0) row.action_mse[f] = sa[f] / n[f], row.state_mse[f] = ss[f] / n[f];
      }
      if (root) log.append(row);
      const std::size_t active = family_index(plan.stages()[std::size_t(r.stage)].family);
      progress.update((done - first) * B, {{"stage", double(r.stage)}, {"loss", row.loss},
                                           {"val_action", row.action_mse[active]}});
      acc = Row{};
      in_row = 0;
      t0 = std::chrono::steady_clock::now(), batches_timed = 0;
      double stopping = stop.requested() ? 1 : 0;  // a signal to any rank stops them all, at a row
      if (ranks > 1) comm.sum(std::span<double>(&stopping, 1));
      if (stopping > 0 && !stop.requested()) run::StopSignal::request(SIGTERM);
      if (stage_end && !plan.mixed())
        save(dir.file("stage-" + std::to_string(r.stage) + "-" + plan.stages()[std::size_t(r.stage)].family +
                      ".safetensors"));
      if (done >= next_ckpt || stop.requested() || trainer.finished()) {
        if (root) log.sync(), vlog.sync();
        save(ckpt);
        next_ckpt = (done / every_ckpt + 1) * every_ckpt;
      }
      if (stop.requested()) break;
    }
    if (root)
      write_plot(dir.file("pretraining.svg"), log, data, plan,
               "ODM pretraining (preset " + s.preset + ", seed " + std::to_string(s.seed) + ")");
  } catch (const pretrain::NonFiniteError& e) {
    const std::string why = std::string("odm pretrain: stopped: ") + e.what() + "\nthe last good checkpoint is " +
                            (std::filesystem::exists(ckpt) ? ckpt : "(none yet)");
    if (ranks > 1) comm.abort(why);  // the other ranks may wait in a collective: end them all
    std::fprintf(stderr, "%s\n", why.c_str());
    return 1;
  }
  if (stop.requested()) {
    std::printf("stopped by %s at batch %ld; continue with --resume %s\n", stop.name(), trainer.batches_done(),
                ckpt.c_str());
    return 128 + stop.signal();
  }
  std::printf("done: %ld batches (%ld samples); wrote %s, progress.csv, validation.csv, pretraining.svg\n",
              trainer.batches_done(), trainer.samples_done(), ckpt.c_str());
  return 0;
}

int evaluate_pretrained(const std::string& checkpoint, const std::string& body, long episodes, long seed,
                        long copies, bool json) {
  const auto meta = run::RunMetadata::read(checkpoint);
  const PretrainSettings s =
      resolve_pretrain_settings(parse_pretrain_config(meta.text("odm.pretrain.settings"), checkpoint, ""), "", {});
  std::vector<model::BodyFamily> families;
  {
    std::istringstream in(meta.text("odm.pretrain.families"));
    for (std::string line; std::getline(in, line);) {
      std::istringstream l(line);
      model::BodyFamily f;
      if (!(l >> f.name >> f.joints >> f.obs_per_joint >> f.act_per_joint >> f.extero))
        throw io::CheckpointError(checkpoint + ": metadata 'odm.pretrain.families' line '" + printable(line, 60) +
                                  "' is not 'name K n m x'");
      families.push_back(f);
    }
  }
  Model model(s.model, families);
  io::load_checkpoint<float>(checkpoint, model, io::LoadOptions{.allow_extra = true});
  std::istringstream in(meta.text("odm.pretrain.bodies"));
  Index i = 0;
  bool any = false;
  for (std::string line; std::getline(in, line); ++i) {
    const auto t1 = line.find('\t'), t2 = line.rfind('\t');
    if (t1 == std::string::npos || t2 == t1)
      throw io::CheckpointError(checkpoint + ": metadata 'odm.pretrain.bodies' line '" + printable(line, 60) +
                                "' is not 'body<TAB>family<TAB>env'");
    const std::string name = line.substr(0, t1), family = line.substr(t1 + 1, t2 - t1 - 1), env = line.substr(t2 + 1);
    if (!body.empty() && body != env && body != name) continue;
    any = true;
    const std::string p = "odm.pretrain.body." + std::to_string(i);
    const auto mean = io::decode_numbers(meta.entries(), p + ".obs_mean");
    const auto std_ = io::decode_numbers(meta.entries(), p + ".obs_std");
    with_body(env, [&]<class E>(const Body<E>& b) {
      NormalizedEnvs<E> envs(b, copies, 1, 0.99, 1e30);  // no clipping: the sampler clips nothing
      const env::Morphology& mo = envs.raw.morphology();
      if (Index(mean.size()) != mo.flat_obs_size() || mean.size() != std_.size())
        throw std::invalid_argument("body '" + env + "' has " + std::to_string(mo.flat_obs_size()) +
                                    " observations; the checkpoint's statistics for '" + name + "' have " +
                                    std::to_string(mean.size()));
      env::RunningMeanStd::State st;
      st.mean = Eigen::Map<const Eigen::VectorXd>(mean.data(), Index(mean.size()));
      st.var.resize(Index(std_.size()));
      for (std::size_t j = 0; j < std_.size(); ++j) st.var[Index(j)] = std_[j] > 0 ? std_[j] * std_[j] : 1.0;
      st.count = 1;
      envs.obs.load_state(st);
      envs.obs.set_training(false);
      rl::OdmActorCritic<float> policy(model, family, mo);
      rl::WindowedActor<rl::OdmActorCritic<float>> agent(policy, copies);
      const rl::EvaluationResult r = rl::evaluate(envs.obs, agent, episodes, std::uint64_t(seed), true);
      if (json) {
        std::string returns;
        for (std::size_t k = 0; k < r.returns.size(); ++k) returns += (k ? "," : "") + json_number(r.returns[k]);
        std::printf("{\"algo\": \"pretrain\", \"body\": %s, \"checkpoint\": %s, \"episodes\": %ld, "
                    "\"mode\": \"deterministic\", \"seed\": %ld, \"mean_return\": %s, \"std_return\": %s, "
                    "\"mean_length\": %s, \"returns\": [%s]}\n",
                    json_string(env).c_str(), json_string(checkpoint).c_str(), long(r.episodes), seed,
                    json_number(r.mean_return).c_str(), json_number(r.std_return).c_str(),
                    json_number(r.mean_length).c_str(), returns.c_str());
      } else {
        std::printf("pretrained (wo finetune) on %s, %ld episodes (deterministic): return %.3f +- %.3f, "
                    "length %.1f +- %.1f\n",
                    env.c_str(), long(r.episodes), r.mean_return, r.std_return, r.mean_length, r.std_length);
      }
      return 0;
    });
  }
  if (!any) throw std::invalid_argument("--body: " + checkpoint + " has no body '" + printable(body) + "'");
  return 0;
}

}  // namespace odm::examples
