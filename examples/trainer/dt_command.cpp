// `odm train --algo dt` and `odm eval --algo dt`: the composition of the Decision Transformer
// (include/odm/model/decision_transformer.hpp), its offline trainer (include/odm/offline), a
// dataset file (data::read_d4rl), the run machinery of include/odm/run (run directory, progress
// log, checkpoints with the whole run state for an exact resume, the stop signal) and the acting
// path (rl::DtAgent through rl::evaluate). docs/baselines.md, docs/design/0070. Under
// `mpirun -np N` each batch's shards are shared out over the ranks (offline::DtTrainer,
// docs/design/0064): rank 0 alone prints and writes; a checkpoint holds every rank's streams.
#include "dt_command.hpp"

#include <chrono>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <limits>
#include <sstream>

#include "../common/bodies.hpp"
#include "../common/cli.hpp"
#include "eval_command.hpp"
#include "job.hpp"
#include "odm/io/checkpoint.hpp"
#include "odm/io/progress.hpp"
#include "odm/io/svg_plot.hpp"
#include "odm/kernels/threads.hpp"
#include "odm/model/decision_transformer.hpp"
#include "odm/offline/dt_trainer.hpp"
#include "odm/rl/dt_agent.hpp"
#include "odm/rl/evaluate.hpp"
#include "odm/run/progress_log.hpp"
#include "odm/run/run_checkpoint.hpp"
#include "odm/run/run_directory.hpp"
#include "odm/run/stop_signal.hpp"
#ifdef ODM_EXAMPLES_HDF5
#include "odm/data/d4rl_file.hpp"
#endif

namespace odm::examples {
namespace {

using Model = model::DecisionTransformer<float>;

// Everything that defines a DT run; stored in its checkpoint as "key = value" lines, so a resume
// is the same run and `odm eval` rebuilds the same model.
struct DtSettings {
  std::string dataset;   // absolute path
  std::string body;      // the body `odm eval` plays ("" = the dataset's body name)
  long steps = 100000;   // updates (the DT code: 10 iterations x 10k)
  long seed = 0;
  long batch = 64, context = 20, width = 128, layers = 3, max_timestep = 1000, warmup = 10000;
  double lr = 1e-4, weight_decay = 1e-4, clip = 0.25, dropout = 0.1, return_scale = 1e-3;
  long log_every = 100, checkpoint_every = 1000;
  long shards = 1;  // micro-batches with their own streams (mpirun -np N: N unless --shards)

  std::string text() const {
    std::ostringstream o;
    o.precision(17);
    o << "dataset = " << dataset << "\nbody = " << body << "\nsteps = " << steps << "\nseed = " << seed
      << "\nbatch = " << batch << "\ncontext = " << context << "\nwidth = " << width << "\nlayers = " << layers
      << "\nmax_timestep = " << max_timestep << "\nwarmup = " << warmup << "\nlr = " << lr
      << "\nweight_decay = " << weight_decay << "\nclip = " << clip << "\ndropout = " << dropout
      << "\nreturn_scale = " << return_scale << "\nlog_every = " << log_every
      << "\ncheckpoint_every = " << checkpoint_every << "\nshards = " << shards << "\n";
    return o.str();
  }
  static DtSettings parse(const std::string& text, const std::string& where) {
    DtSettings s;
    std::istringstream in(text);
    for (std::string line; std::getline(in, line);) {
      const auto eq = line.find(" = ");
      if (eq == std::string::npos) throw io::CheckpointError(where + ": DT settings line '" + printable(line, 60) + "'");
      const std::string k = line.substr(0, eq), v = line.substr(eq + 3);
      auto num = [&] { return std::stod(v); };
      if (k == "dataset") s.dataset = v;
      else if (k == "body") s.body = v;
      else if (k == "steps") s.steps = long(num());
      else if (k == "seed") s.seed = long(num());
      else if (k == "batch") s.batch = long(num());
      else if (k == "context") s.context = long(num());
      else if (k == "width") s.width = long(num());
      else if (k == "layers") s.layers = long(num());
      else if (k == "max_timestep") s.max_timestep = long(num());
      else if (k == "warmup") s.warmup = long(num());
      else if (k == "lr") s.lr = num();
      else if (k == "weight_decay") s.weight_decay = num();
      else if (k == "clip") s.clip = num();
      else if (k == "dropout") s.dropout = num();
      else if (k == "return_scale") s.return_scale = num();
      else if (k == "log_every") s.log_every = long(num());
      else if (k == "checkpoint_every") s.checkpoint_every = long(num());
      else if (k == "shards") s.shards = long(num());  // absent in runs from before shards: 1
      else throw io::CheckpointError(where + ": unknown DT setting '" + printable(k, 40) + "'");
    }
    return s;
  }
  model::DtConfig model_config(const env::Morphology& b) const {
    model::DtConfig c;
    c.state_dim = b.flat_obs_size(), c.act_dim = b.flat_action_size();
    c.context = context, c.width = width, c.layers = layers, c.max_timestep = max_timestep, c.dropout = dropout;
    return c;
  }
  offline::DtTrainerConfig trainer_config() const {
    return {.batch = batch, .lr = lr, .weight_decay = weight_decay, .warmup = warmup, .clip_norm = clip,
            .return_scale = return_scale, .seed = std::uint64_t(seed), .shards = Index(shards)};
  }
};

data::Dataset read_dataset(const std::string& path) {
#ifdef ODM_EXAMPLES_HDF5
  if (const std::string why = io::unreadable_reason(path); !why.empty())
    throw std::invalid_argument("--dataset: " + why);
  return data::read_d4rl(path);
#else
  throw std::invalid_argument("--dataset " + path + ": this odm was built without HDF5 (libhdf5-dev), "
                              "so it cannot read dataset files");
#endif
}

// The best episode return in the data: the default target (the DT code conditions on returns
// at and above the data's best).
double best_return(const data::Dataset& d) {
  const auto s = d.episode_starts();
  double best = -std::numeric_limits<double>::infinity();
  for (std::size_t e = 0; e + 1 < s.size(); ++e)
    best = std::max(best, d.rewards.segment(s[e], s[e + 1] - s[e]).cast<double>().sum());
  return best;
}

// The body `odm eval` plays must be the dataset's: same name and layout (walker2d and
// halfcheetah share n_s and n_a, so sizes alone would not tell them apart).
void check_same_body(const env::Morphology& env_body, const std::string& data_body, Index ns, Index na,
                     const std::string& what) {
  if (env_body.name != data_body || env_body.flat_obs_size() != ns || env_body.flat_action_size() != na)
    throw std::invalid_argument(what + ": the data is of body '" + printable(data_body) + "' (n_s " +
                                std::to_string(ns) + ", n_a " + std::to_string(na) + "); body '" + env_body.name +
                                "' (n_s " + std::to_string(env_body.flat_obs_size()) + ", n_a " +
                                std::to_string(env_body.flat_action_size()) + ") is another body");
}

struct DtRow {
  long step = 0;
  double lr = 0, loss = 0, grad_norm = 0, samples_per_second = 0;
};
std::vector<run::Column<DtRow>> dt_row_columns() {
  return {{"step", [](const DtRow& r) { return double(r.step); }, run::integer},
          {"lr", [](const DtRow& r) { return r.lr; }},
          {"action_mse", [](const DtRow& r) { return r.loss; }},
          {"grad_norm", [](const DtRow& r) { return r.grad_norm; }},
          {"samples_per_second", [](const DtRow& r) { return r.samples_per_second; }}};
}

const char* kHelp =
    "odm train --algo dt: the Decision Transformer trained offline on one dataset (D4RL layout)\n\n"
    "  odm train --algo dt --dataset data/hopper/medium.hdf5 [--body hopper] --out runs/dt-hopper-medium\n"
    "  odm train --algo dt ... --resume runs/dt-hopper-medium/checkpoint.safetensors   (bit for bit)\n"
    "  odm eval --algo dt --checkpoint runs/dt-hopper-medium/checkpoint.safetensors --target-return 3600\n\n"
    "Defaults are the DT paper's gym settings (context 20, width 128, 3 layers, 1 head, dropout 0.1,\n"
    "AdamW lr 1e-4 wd 1e-4, warm-up 10k, clip 0.25, batch 64, returns-to-go / 1000, 100k updates).\n"
    "--body names the environment `odm eval` plays (default: the dataset's body name); it must be the\n"
    "dataset's body. --shards N splits each batch into N micro-batches with their own streams; under\n"
    "mpirun -np N (default N shards) the ranks share them out, the same run as one process with N shards.";

}  // namespace

std::string algo_flag(int argc, char** argv) {
  for (int i = 1; i < argc; ++i) {
    if (std::strcmp(argv[i], "--algo") == 0 && i + 1 < argc) return argv[i + 1];
    if (std::strncmp(argv[i], "--algo=", 7) == 0) return argv[i] + 7;
  }
  return "";
}

int train_dt(int argc, char** argv, dist::Communicator& comm) {
  const int ranks = comm.size();
  const bool root = comm.is_root();
  if (!root && std::freopen("/dev/null", "w", stdout) == nullptr)  // rank 0 alone prints and writes
    throw IoError("cannot silence rank " + std::to_string(comm.rank()) + "'s output");
  Cli cli(argc, argv, kHelp);
  (void)cli.text("algo", "dt");
  DtSettings s;
  const std::string dataset = cli.text("dataset", "");
  const std::string body_flag = cli.text("body", "");
  const std::string resume = cli.text("resume", "");
  const bool overwrite = cli.on("overwrite");
  const long threads = cli.integer("threads", 0, 0, 1024);
  const long stop_after = cli.integer("debug-stop-after", 0, 0, 1L << 40);  // tests: a Ctrl-C there
  const long inject_nan = cli.integer("debug-inject-nan", 0, 0, 1L << 40);  // tests: the fault path
  s.steps = cli.integer("steps", s.steps, 1, 1L << 40);
  s.seed = cli.integer("seed", s.seed, 0, 1L << 62);
  s.batch = cli.integer("batch", s.batch, 1, 1 << 20);
  s.context = cli.integer("context", s.context, 1, 4096);
  s.width = cli.integer("width", s.width, 1, 1 << 16);
  s.layers = cli.integer("layers", s.layers, 1, 1024);
  s.max_timestep = cli.integer("max-timestep", s.max_timestep, 1, 1 << 24);
  s.warmup = cli.integer("warmup", s.warmup, 1, 1L << 40);
  s.lr = cli.real("lr", s.lr, 1e-12, 10);
  s.weight_decay = cli.real("weight-decay", s.weight_decay, 0, 10);
  s.clip = cli.real("clip", s.clip, 0, 1e9);
  s.dropout = cli.real("dropout", s.dropout, 0, 0.999);
  s.return_scale = cli.real("return-scale", s.return_scale, 1e-12, 1e12);
  s.log_every = cli.integer("log-every", s.log_every, 1, 1L << 40);
  s.checkpoint_every = cli.integer("checkpoint-every", s.checkpoint_every, 1, 1L << 40);
  s.shards = cli.integer("shards", ranks, 1, 4096);
  std::string out = cli.text("out", "");
  if (!cli.finish()) return 0;
  if (threads > 0) kernels::set_num_threads(int(threads));

  std::optional<run::RunMetadata> resumed;
  if (!resume.empty()) {
    if (const std::string why = io::unreadable_reason(resume); !why.empty())
      throw std::invalid_argument("--resume: " + why);
    resumed = run::RunMetadata::read(resume);
    if (!resumed->has("odm.algo") || resumed->text("odm.algo") != "dt")
      throw std::invalid_argument("--resume: " + resume + " is not a DT checkpoint");
    refuse_other_rank_count(*resumed, resume, ranks);
    for (const char* f : {"dataset", "body", "seed", "batch", "context", "width", "layers", "max-timestep", "warmup",
                          "lr", "weight-decay", "clip", "dropout", "return-scale", "log-every", "checkpoint-every",
                          "shards"})
      if (cli.given(f))
        throw std::invalid_argument(std::string("--") + f + ": --resume continues the run with its own settings "
                                    "(stored in " + resume + "); only --steps may change");
    const long steps = s.steps;
    const bool steps_given = cli.given("steps");
    s = DtSettings::parse(resumed->text("odm.dt.settings"), resume);
    if (steps_given) s.steps = steps;
  } else {
    if (dataset.empty()) throw std::invalid_argument("--dataset: give the dataset file DT trains on");
    s.dataset = std::filesystem::absolute(dataset).lexically_normal().string();
    s.body = body_flag;
  }

  data::Dataset data = read_dataset(s.dataset);  // before the run directory: bad data fails first
  const std::string env_name = s.body.empty() ? data.body.name : s.body;
  with_body(env_name, [&]<class E>(const Body<E>& b) {  // the body must exist and be the data's
    check_same_body(b.make(0).morphology(), data.body.name, data.body.flat_obs_size(),
                       data.body.flat_action_size(), "--body " + env_name);
    return 0;
  });
  Model model(s.model_config(data.body));
  std::mt19937_64 init(std::uint64_t(s.seed));
  model.reset(init);
  offline::DtTrainer<float> trainer(model, data, s.trainer_config(), comm);
  if (out.empty()) out = "runs/dt-" + body_label(env_name) + "-" + std::filesystem::path(s.dataset).stem().string();

  const RankRunFolder dir(out, root, resumed.has_value(), overwrite);  // rank 0 alone writes
  const std::string ckpt = dir.file("checkpoint.safetensors");
  run::ProgressLog<DtRow> log(dir.file("progress.csv"), dt_row_columns());
  if (resumed) {
    io::load_checkpoint<float>(resume, model, trainer.optimizer());
    const std::string key = run::run_state_key(comm.rank());
    auto r = io::StateReader::from_text(resumed->text(key), resume + ": " + key);
    trainer.load_state(r);
    r.finish();
    if (root) log.resume(double(trainer.steps_done()));
    std::printf("resumed %s at step %ld: continues exactly\n", resume.c_str(), trainer.steps_done());
  } else if (root) {
    log.start();
  }
  const std::string settings_text = s.text();
  if (root) io::write_file_atomically(dir.file("settings.txt"), settings_text);
  const double target = best_return(data);
  const auto& st = data.statistics;
  auto save = [&](const std::string& path) {  // every rank calls it: it gathers their states
    io::StateWriter w;
    trainer.save_state(w);
    const std::vector<std::string> states = comm.gather(w.text());
    if (!root) return;
    io::Metadata m;
    m["odm.algo"] = "dt";
    m["odm.body"] = env_name;
    m["odm.dt.dataset_body"] = data.body.name;
    m["odm.dt.act_dim"] = std::to_string(data.body.flat_action_size());
    m["odm.dt.settings"] = settings_text;
    m["odm.dt.obs_mean"] = io::encode_numbers(std::vector<double>(st.obs_mean.data(), st.obs_mean.data() + st.obs_mean.size()));
    m["odm.dt.obs_std"] = io::encode_numbers(std::vector<double>(st.obs_std.data(), st.obs_std.data() + st.obs_std.size()));
    m["odm.dt.best_return"] = io::encode_numbers({target});
    m["odm.seed"] = std::to_string(s.seed);
    m["odm.step"] = std::to_string(trainer.steps_done());
    for (int r = 0; r < ranks; ++r) m[run::run_state_key(r)] = states[std::size_t(r)];
    if (ranks > 1) m["odm.ranks"] = std::to_string(ranks);
    io::save_checkpoint<float>(path, model, trainer.optimizer(), m);
  };

  std::printf("odm train --algo dt: dataset %s (body %s, %ld steps, %ld episodes, best return %.3f), plays %s; "
              "%ld updates of %ld windows of %ld steps, seed %ld -> %s\n",
              s.dataset.c_str(), data.body.name.c_str(), long(data.steps()), long(data.statistics.episodes), target,
              env_name.c_str(), s.steps, s.batch, s.context, s.seed, out.c_str());
  std::printf("%ld parameters; kernel threads %d\n", long(nn::count_parameters(model)), kernels::num_threads());
  if (s.shards > 1)
    std::printf("data parallel: %ld shards of %ld windows, %d rank(s) x %ld shards, %zu bytes per gradient collective\n",
                s.shards, s.batch / s.shards, ranks, s.shards / ranks, trainer.allreduce_bytes());
  run::StopSignal stop;
  const long first = trainer.steps_done();
  io::Progress progress(std::max(s.steps - first, 1L), "dt", 1.0, stdout, "updates");
  DtRow acc;
  long in_row = 0;
  auto t0 = std::chrono::steady_clock::now();
  try {
    while (trainer.steps_done() < s.steps) {
      const offline::DtStepResult r = trainer.step();
      if (inject_nan > 0 && trainer.steps_done() == inject_nan) {
        auto& p = trainer.optimizer().params()[0];
        std::fprintf(stderr, "odm train: --debug-inject-nan: parameter '%s' set to NaN after update %ld\n",
                     p.name.c_str(), trainer.steps_done());
        p.slot->value[0] = std::numeric_limits<float>::quiet_NaN();
      }
      if (stop_after > 0 && trainer.steps_done() == stop_after) run::StopSignal::request(SIGINT);
      acc.loss += r.loss, acc.grad_norm += r.grad_norm, acc.lr = r.lr;
      ++in_row;
      const long done = trainer.steps_done();
      if (done % s.log_every != 0 && done < s.steps) continue;
      DtRow row = acc;
      row.step = done, row.loss /= double(in_row), row.grad_norm /= double(in_row);
      const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      row.samples_per_second = secs > 0 ? double(in_row * s.batch) / secs : 0;
      if (root) log.append(row);
      progress.update(done - first, {{"loss", row.loss}, {"lr", row.lr}});
      acc = DtRow{}, in_row = 0, t0 = std::chrono::steady_clock::now();
      double stopping = stop.requested() ? 1 : 0;  // a signal to any rank stops them all, at a row
      if (ranks > 1) comm.sum(std::span<double>(&stopping, 1));
      if (done % s.checkpoint_every == 0 || stopping > 0 || done >= s.steps) {
        if (root) log.sync();
        save(ckpt);
      }
      if (stopping > 0) break;
    }
    if (!root) return stop.requested() ? 128 + stop.signal() : 0;
    const auto xs = log.column("step"), ys = log.column("action_mse");
    io::SvgPlot plot("DT on " + body_label(env_name) + ", " + std::filesystem::path(s.dataset).filename().string() +
                         " (seed " + std::to_string(s.seed) + ")",
                     "updates", "action MSE");
    plot.log_y = true;
    plot.add("training loss (mean over each row)", xs, ys);
    plot.save(dir.file("training.svg"));
  } catch (const offline::DtNonFiniteError& e) {
    const std::string why = std::string("odm train: stopped: ") + e.what() + "\nthe last good checkpoint is " +
                            (std::filesystem::exists(ckpt) ? ckpt : "(none yet)");
    if (ranks > 1) comm.abort(why);  // the other ranks may wait in a collective: end them all
    std::fprintf(stderr, "%s\n", why.c_str());
    return 1;
  }
  if (stop.requested()) {
    std::printf("stopped by %s at update %ld; continue with --resume %s\n", stop.name(), trainer.steps_done(),
                ckpt.c_str());
    return 128 + stop.signal();
  }
  std::printf("done: %ld updates; wrote %s, progress.csv, training.svg\n", trainer.steps_done(), ckpt.c_str());
  return 0;
}

int evaluate_dt(const std::string& checkpoint, const std::string& body, double target_return, long episodes,
                long seed, long copies, bool json) {
  if (checkpoint.empty()) throw std::invalid_argument("--checkpoint: needed to play a DT policy");
  if (const std::string why = io::unreadable_reason(checkpoint); !why.empty())
    throw std::invalid_argument("--checkpoint: " + why);
  const auto meta = run::RunMetadata::read(checkpoint);
  if (!meta.has("odm.algo") || meta.text("odm.algo") != "dt")
    throw std::invalid_argument("--checkpoint: " + checkpoint + " is not a DT checkpoint (odm train --algo dt)");
  const DtSettings s = DtSettings::parse(meta.text("odm.dt.settings"), checkpoint);
  const std::string env_name = body.empty() ? meta.text("odm.body") : body;
  const std::string data_body = meta.text("odm.dt.dataset_body");
  const auto mean = io::decode_numbers(meta.entries(), "odm.dt.obs_mean");
  const auto std_ = io::decode_numbers(meta.entries(), "odm.dt.obs_std");
  const double target = std::isnan(target_return) ? io::decode_numbers(meta.entries(), "odm.dt.best_return").at(0)
                                                  : target_return;
  return with_body(env_name, [&]<class E>(const Body<E>& b) {
    env::VectorEnv<E> venv(b.make, copies, 1);
    const env::Morphology& mo = venv.morphology();
    check_same_body(mo, data_body, Index(mean.size()), Index(meta.integer("odm.dt.act_dim", 1, 1 << 20)),
                    "--body " + env_name);
    Model model(s.model_config(mo));
    io::load_checkpoint<float>(checkpoint, model, io::LoadOptions{.allow_extra = true});
    rl::DtAgent<float> agent(model, mo, Eigen::Map<const Eigen::VectorXd>(mean.data(), Index(mean.size())),
                             Eigen::Map<const Eigen::VectorXd>(std_.data(), Index(std_.size())), target,
                             s.return_scale, copies);
    const rl::EvaluationResult r = rl::evaluate(venv, agent, episodes, std::uint64_t(seed), true);
    report_evaluation("dt", env_name, checkpoint, "deterministic", seed, r, json,
                      "\"target_return\": " + json_number(target) + ", ",
                      " conditioned on return " + std::to_string(target));
    return 0;
  });
}

}  // namespace odm::examples
