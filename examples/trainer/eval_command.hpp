// `odm eval`: a trained policy's checkpoint (or the Random baseline) for N episodes (100 unless
// --episodes says otherwise), mean +- std
// of return and length, deterministic unless --stochastic; --json prints one JSON object with
// every episode's return and length instead of the sentence.
#pragma once

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <string>

#include "../common/bodies.hpp"
#include "../common/cli.hpp"
#include "../common/settings.hpp"
#include "dt_command.hpp"
#include "metamorph_command.hpp"
#include "finetune_command.hpp"
#include "pretrain_command.hpp"
#include "odm/rl/evaluate.hpp"
#include "odm/rl/gaussian_actor.hpp"
#include "odm/rl/mlp_actor_critic.hpp"
#include "odm/rl/random_policy.hpp"
#include "odm/run/run_checkpoint.hpp"

namespace odm::examples {

using Policy = rl::MlpActorCritic<float>;  // the policy `odm train` trains

inline std::string json_string(const std::string& s) {
  std::string out = "\"";
  for (unsigned char c : s) {
    if (c == '"' || c == '\\') out += '\\', out += char(c);
    else if (c < 0x20) {
      char buf[8];
      std::snprintf(buf, sizeof buf, "\\u%04x", c);
      out += buf;
    } else out += char(c);
  }
  return out + "\"";
}

inline std::string json_number(double x) {
  if (!std::isfinite(x)) return "null";
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.17g", x);
  return buf;
}

// The policy a command plays on a body: --algo random (uniform actions; needs body) or ppo (the
// checkpoint's policy, on observations normalised with its frozen statistics where it trained so).
// Calls f(body, raw, env, agent): raw is the body's vector environment of `copies`, env what the
// agent acts on (raw itself, or its normaliser). body is set to the checkpoint's body, and a body
// given that differs from it is refused.
template <class F>
void play(const std::string& algo, const std::string& checkpoint, std::string& body, Index copies,
          int threads, F&& f) {
  if (algo == "random") {
    if (body.empty()) throw std::invalid_argument("--algo random needs --body");
    with_body(body, [&]<class E>(const Body<E>& b) {
      env::VectorEnv<E> venv(b.make, copies, threads);
      rl::RandomPolicy random(venv.morphology());
      f(b, venv, venv, random);
      return 0;
    });
  } else if (algo == "ppo") {
    if (checkpoint.empty()) throw std::invalid_argument("--checkpoint: needed to play a PPO policy");
    if (const std::string why = io::unreadable_reason(checkpoint); !why.empty())
      throw std::invalid_argument("--checkpoint: " + why);
    const auto meta = run::RunMetadata::read(checkpoint);
    const std::string& trained = meta.text("odm.body");
    if (!body.empty() && body != trained)
      throw std::invalid_argument("--body: the checkpoint was trained on '" + printable(trained) +
                                  "', not '" + body + "'");
    body = trained;
    const TrainSettings settings = settings_from_stored(meta.text("odm.config"), checkpoint);
    const rl::PpoConfig& config = settings.ppo;
    with_body(body, [&]<class E>(const Body<E>& b) {
      NormalizedEnvs<E> envs(b, copies, threads, config.gamma, config.normalization_clip);
      Policy policy(envs.raw.morphology(), settings.policy);
      io::load_checkpoint<float>(checkpoint, policy, io::LoadOptions{.allow_extra = true});
      rl::GaussianActor<Policy> actor(policy, copies);
      if (config.normalize_observations) {
        envs.obs.load_state(meta.normaliser("odm.obs_norm", envs.raw.morphology().flat_obs_size()));
        envs.obs.set_training(false);
        f(b, envs.raw, envs.obs, actor);
      } else {
        f(b, envs.raw, envs.raw, actor);
      }
      return 0;
    });
  } else {
    throw std::invalid_argument("--algo: unknown algorithm '" + printable(algo) + "' (known: ppo, dt, random)");
  }
}

// One evaluation's result, as every agent's is printed: a sentence, or one JSON object with every
// episode (extra_json: more "key": value, pairs; extra_text: more words for the sentence).
inline void report_evaluation(const std::string& algo, const std::string& body, const std::string& checkpoint,
                              const std::string& mode, long seed, const rl::EvaluationResult& r, bool json,
                              const std::string& extra_json = "", const std::string& extra_text = "") {
  if (json) {
    std::string returns, lengths;
    for (std::size_t k = 0; k < r.returns.size(); ++k) {
      returns += (k ? "," : "") + json_number(r.returns[k]);
      lengths += (k ? "," : "") + std::to_string(r.lengths[k]);
    }
    std::printf("{\"algo\": %s, \"body\": %s, \"checkpoint\": %s, \"episodes\": %ld, \"mode\": %s, "
                "\"seed\": %ld, %s\"mean_return\": %s, \"std_return\": %s, \"mean_length\": %s, "
                "\"std_length\": %s, \"returns\": [%s], \"lengths\": [%s]}\n",
                json_string(algo).c_str(), json_string(body).c_str(),
                checkpoint.empty() ? "null" : json_string(checkpoint).c_str(), long(r.episodes),
                json_string(mode).c_str(), seed, extra_json.c_str(), json_number(r.mean_return).c_str(),
                json_number(r.std_return).c_str(), json_number(r.mean_length).c_str(),
                json_number(r.std_length).c_str(), returns.c_str(), lengths.c_str());
    return;
  }
  std::printf("%s on %s, %ld episodes (%s%s): return %.3f +- %.3f, length %.1f +- %.1f\n", algo.c_str(), body.c_str(),
              long(r.episodes), mode.c_str(), extra_text.c_str(), r.mean_return, r.std_return, r.mean_length,
              r.std_length);
}

// odm eval: every agent through rl::evaluate on the same episodes (the same --seed and --envs give
// every agent the same reset seeds). An agent with its own loader (a pretraining checkpoint, DT)
// is dispatched to it below; ppo and random go through play().
inline int evaluate(int argc, char** argv) {
  Cli cli(argc, argv, "odm eval: run a trained policy (or the Random baseline) for N episodes");
  const std::string checkpoint = cli.text("checkpoint", "");
  const std::string algo = cli.text("algo", "ppo");
  const std::string body_flag = cli.text("body", ""), unimal = cli.text("unimal", "");
  const std::string task = cli.text("task", "flat");
  std::string body = body_flag.empty() && unimal.empty() ? "" : body_name(body_flag, unimal, task);
  const long episodes = cli.integer("episodes", 100, 1, 1'000'000);
  const long seed = cli.integer("seed", 12345, 0, 1L << 62);
  const long copies = cli.integer("envs", 4, 1, 4096);
  const bool stochastic = cli.on("stochastic", "sample actions instead of taking the mean");
  const bool json = cli.on("json", "print one JSON object with every episode");
  const std::string target_text = cli.text("target-return", "");  // DT only; default: the data's best
  if (!cli.finish()) return 0;
  double target = std::numeric_limits<double>::quiet_NaN();
  if (!target_text.empty()) {
    char* end = nullptr;
    target = std::strtod(target_text.c_str(), &end);
    if (end == target_text.c_str() || *end != '\0' || !std::isfinite(target))
      throw std::invalid_argument("--target-return: '" + printable(target_text) + "' is not a finite number");
  }
  if (algo == "ppo" && !checkpoint.empty() && is_pretrain_checkpoint(checkpoint)) {  // wo finetune
    if (stochastic) throw std::invalid_argument("--stochastic: a pretrained model is evaluated deterministically");
    return evaluate_pretrained(checkpoint, body, episodes, seed, copies, json);
  }
  if (algo == "dt") {  // its own agent: conditioned on a return, deterministic
    if (stochastic) throw std::invalid_argument("--stochastic: the Decision Transformer's policy is deterministic");
    return evaluate_dt(checkpoint, body, target, episodes, seed, copies, json);
  }
  if (!target_text.empty())
    throw std::invalid_argument("--target-return: only --algo dt is conditioned on a return");
  if (algo == "ppo" && !checkpoint.empty() && is_finetune_checkpoint(checkpoint))  // odm finetune's
    return evaluate_finetuned(checkpoint, body, episodes, seed, copies, stochastic, json);
  if ((algo == "ppo" || algo == "metamorph") && !checkpoint.empty() && is_metamorph_checkpoint(checkpoint))
    return evaluate_metamorph(checkpoint, body, episodes, seed, copies, stochastic, json);
  rl::EvaluationResult r;
  play(algo, checkpoint, body, copies, 2, [&](const auto&, auto&, auto& env, auto& agent) {
    r = rl::evaluate(env, agent, episodes, std::uint64_t(seed), algo != "random" && !stochastic);
  });
  report_evaluation(algo, body, checkpoint, algo == "random" ? "uniform actions" : stochastic ? "stochastic" : "deterministic",
                    seed, r, json);
  return 0;
}

}  // namespace odm::examples
