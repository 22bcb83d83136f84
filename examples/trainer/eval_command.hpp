// `odm eval`: a trained policy's checkpoint (or the Random baseline) for N episodes, mean +- std
// of return and length, deterministic unless --stochastic 1.
#pragma once

#include <cstdio>
#include <string>

#include "../common/bodies.hpp"
#include "../common/cli.hpp"
#include "../common/config_text.hpp"
#include "odm/rl/evaluate.hpp"
#include "odm/rl/gaussian_actor.hpp"
#include "odm/rl/mlp_actor_critic.hpp"
#include "odm/rl/random_policy.hpp"
#include "odm/run/run_checkpoint.hpp"

namespace odm::examples {

using Policy = rl::MlpActorCritic<float>;  // the policy `odm train` trains

inline int evaluate(int argc, char** argv) {
  Cli cli(argc, argv, "odm eval: run a trained policy (or the Random baseline) for N episodes");
  const std::string checkpoint = cli.text("checkpoint", "");
  const std::string algo = cli.text("algo", "ppo");
  const std::string body_flag = cli.text("body", ""), unimal = cli.text("unimal", "");
  std::string body = body_flag.empty() && unimal.empty() ? "" : body_name(body_flag, unimal);
  const long episodes = cli.integer("episodes", 20, 1, 1'000'000);
  const long seed = cli.integer("seed", 12345, 0, 1L << 62);
  const long copies = cli.integer("envs", 4, 1, 4096);
  const long stochastic = cli.integer("stochastic", 0, 0, 1);
  if (!cli.finish()) return 0;
  rl::EvaluationResult r;
  if (algo == "random") {
    if (body.empty()) throw std::invalid_argument("--algo random needs --body");
    with_body(body, [&]<class E>(const Body<E>& b) {
      env::VectorEnv<E> venv(b.make, copies, 2);
      rl::RandomPolicy random(venv.morphology());
      r = rl::evaluate(venv, random, episodes, std::uint64_t(seed), false);
      return 0;
    });
  } else if (algo == "ppo") {
    if (checkpoint.empty()) throw std::invalid_argument("--checkpoint: needed to evaluate a PPO policy");
    if (const std::string why = io::unreadable_reason(checkpoint); !why.empty())
      throw std::invalid_argument("--checkpoint: " + why);
    const auto meta = run::RunMetadata::read(checkpoint);
    const std::string& trained = meta.text("odm.body");
    if (!body.empty() && body != trained)
      throw std::invalid_argument("--body: the checkpoint was trained on '" + printable(trained) +
                                  "', not '" + body + "'");
    body = trained;
    const rl::PpoConfig config = config_from_text(meta.text("odm.config"), checkpoint, {});
    with_body(body, [&]<class E>(const Body<E>& b) {
      NormalizedEnvs<E> envs(b, copies, 2, config.gamma, config.normalization_clip);
      Policy policy(envs.raw.morphology());
      io::load_checkpoint<float>(checkpoint, policy, io::LoadOptions{.allow_extra = true});
      rl::GaussianActor<Policy> actor(policy, copies);
      if (config.normalize_observations) {
        envs.obs.load_state(meta.normaliser("odm.obs_norm", envs.raw.morphology().flat_obs_size()));
        envs.obs.set_training(false);
        r = rl::evaluate(envs.obs, actor, episodes, std::uint64_t(seed), stochastic == 0);
      } else {
        r = rl::evaluate(envs.raw, actor, episodes, std::uint64_t(seed), stochastic == 0);
      }
      return 0;
    });
  } else {
    throw std::invalid_argument("--algo: unknown algorithm '" + printable(algo) + "' (known: ppo, random)");
  }
  std::printf("%s on %s, %ld episodes (%s): return %.3f +- %.3f, length %.1f +- %.1f\n", algo.c_str(),
              body.c_str(), episodes, algo == "random" ? "uniform actions"
                                      : stochastic ? "stochastic" : "deterministic",
              r.mean_return, r.std_return, r.mean_length, r.std_length);
  return 0;
}

}  // namespace odm::examples
