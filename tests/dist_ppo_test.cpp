// Data-parallel PPO over MPI (docs/design/0064), run as `mpirun -np 2 dist_ppo_test MODE`:
//   equivalence  each rank trains its half of 4 pure C++ reacher copies (2 shards, observation
//                and reward normalisation on, minibatches with a tail, approx-KL stop armed) in
//                double; the two replicas must end bit-equal, and rank 0 then reruns the same run
//                on one process with the same 2 shards and all 4 copies: the parameters, Adam's
//                moments and the normalisers must agree to 1e-9 relative.
//   throw        rank 1 raises an error in its second iteration: the job must end (mpirun exits
//                non-zero) with "rank 1 of 2" and the reason, not hang (tests/dist/faults.sh).
//   kill         rank 1 kills itself with SIGKILL mid-run: the job must end (tests/dist/faults.sh).
// Prints "dist_ppo_test: <mode> ok" on rank 0 when every check holds; exits 1 naming the check.
#include <signal.h>

#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "odm/dist/mpi_communicator.hpp"
#include "odm/env/normalize_observation.hpp"
#include "odm/env/planar_reacher.hpp"
#include "odm/env/scale_reward.hpp"
#include "odm/env/time_limit.hpp"
#include "odm/env/vector_env.hpp"
#include "odm/rl/mlp_actor_critic.hpp"
#include "odm/rl/ppo.hpp"

namespace {

using namespace odm;
using Reacher = env::TimeLimit<env::PlanarReacher>;
using Vec = env::VectorEnv<Reacher>;
using Normalized = env::ScaleReward<env::NormalizeObservation<Vec>>;

constexpr Index kGlobalCopies = 4;
constexpr int kIterations = 4;

rl::PpoConfig config() {
  rl::PpoConfig c = rl::PpoConfig::sb3();
  c.steps_per_env = 40;  // 160 samples; minibatch 48 leaves a tail of 16 (8 per shard)
  c.minibatch = 48;
  c.epochs = 3;
  c.target_kl = 0.05;
  c.shards = 2;
  return c;
}

// Everything a replica holds that the run changes: parameters, Adam's moments, normalisers.
struct RunState {
  std::vector<double> params, moments, norms;
};

template <class P, class E>
RunState state_of(P& policy, rl::Ppo<E, P>& ppo, const Normalized& env) {
  RunState s;
  for (const auto& p : policy.parameters()) s.params.insert(s.params.end(), p.slot->value, p.slot->value + p.size());
  for (std::size_t i = 0; i < policy.parameters().size(); ++i) {
    const auto& st = ppo.optimizer().state(i);
    s.moments.push_back(double(st.step));
    s.moments.insert(s.moments.end(), st.exp_avg.data(), st.exp_avg.data() + st.exp_avg.size());
    s.moments.insert(s.moments.end(), st.exp_avg_sq.data(), st.exp_avg_sq.data() + st.exp_avg_sq.size());
  }
  const auto& o = env.inner().statistics();
  s.norms.insert(s.norms.end(), o.mean().data(), o.mean().data() + o.dim());
  s.norms.insert(s.norms.end(), o.var().data(), o.var().data() + o.dim());
  s.norms.push_back(o.count());
  s.norms.push_back(env.statistics().var()[0]);
  return s;
}

struct Run {
  Vec venv;
  env::NormalizeObservation<Vec> obs;
  Normalized env;
  rl::MlpActorCritic<double> policy;
  rl::Ppo<Normalized, rl::MlpActorCritic<double>> ppo;
  Run(Index copies, dist::Communicator& comm, std::uint64_t init_seed)
      : venv([](Index) { return Reacher(env::PlanarReacher{}, 30); }, copies, 1),
        obs(venv), env(obs, 0.99), policy(venv.morphology()),
        ppo(env, policy_after_reset(init_seed), config(), 11, comm) {
    obs.set_communicator(&comm);
    env.set_communicator(&comm);
  }
  rl::MlpActorCritic<double>& policy_after_reset(std::uint64_t seed) {
    std::mt19937_64 rng(seed);
    policy.reset(rng);
    return policy;
  }
};

int fail(dist::Communicator& comm, const std::string& what) {
  std::fprintf(stderr, "dist_ppo_test: rank %d: %s\n", comm.rank(), what.c_str());
  return 1;
}

double worst_relative(const std::vector<double>& a, const std::vector<double>& b) {
  double worst = a.size() == b.size() ? 0.0 : INFINITY;
  for (std::size_t i = 0; i < a.size() && i < b.size(); ++i)
    worst = std::max(worst, std::abs(a[i] - b[i]) / std::max(1.0, std::abs(b[i])));
  return worst;
}

std::string bytes_of(const std::vector<double>& v) {
  return std::string(reinterpret_cast<const char*>(v.data()), v.size() * sizeof(double));
}

int equivalence(dist::Communicator& comm) {
  if (comm.size() != 2) return fail(comm, "run me with mpirun -np 2");
  // Rank 1 starts from other parameters: the broadcast must replace them with rank 0's.
  Run run(kGlobalCopies / 2, comm, comm.rank() == 0 ? 5 : 6);
  for (int i = 0; i < kIterations; ++i) run.ppo.iterate();
  const RunState mine = state_of(run.policy, run.ppo, run.env);
  const auto all = comm.gather(bytes_of(mine.params) + bytes_of(mine.norms) + bytes_of(mine.moments));
  if (!comm.is_root()) return 0;
  if (all[0] != all[1]) return fail(comm, "the two replicas differ after training");
  dist::SingleProcess one;
  Run reference(kGlobalCopies, one, 5);
  for (int i = 0; i < kIterations; ++i) reference.ppo.iterate();
  const RunState ref = state_of(reference.policy, reference.ppo, reference.env);
  const double dp = worst_relative(mine.params, ref.params), dn = worst_relative(mine.norms, ref.norms),
               dm = worst_relative(mine.moments, ref.moments);
  std::printf("dist_ppo_test: 2 ranks vs 1 rank with 2 shards after %d iterations: parameters %.3g, "
              "normalisers %.3g (worst relative difference), timesteps %ld and %ld, %zu bytes per "
              "gradient collective; Adam's moments %.3g\n",
              kIterations, dp, dn, run.ppo.timesteps(), reference.ppo.timesteps(), run.ppo.allreduce_bytes(), dm);
  if (!(dp < 1e-9) || !(dn < 1e-9) || !(dm < 1e-9)) return fail(comm, "the 2-rank run differs from the 1-rank run");
  if (run.ppo.timesteps() != reference.ppo.timesteps()) return fail(comm, "timesteps differ");
  // The logs are the whole job's: every rank's episodes, in one process's order.
  const auto& a = run.ppo.stats();
  const auto& b = reference.ppo.stats();
  std::printf("dist_ppo_test: episodes %ld and %ld, ep_rew_mean %.12g and %.12g, last rollout's episodes %zu and %zu\n",
              a.episodes, b.episodes, a.ep_rew_mean, b.ep_rew_mean, run.ppo.finished_episodes().size(),
              reference.ppo.finished_episodes().size());
  if (a.episodes != b.episodes || !(std::abs(a.ep_rew_mean - b.ep_rew_mean) <= 1e-9 * std::abs(b.ep_rew_mean)))
    return fail(comm, "the episode statistics differ");
  if (run.ppo.finished_episodes().size() != reference.ppo.finished_episodes().size())
    return fail(comm, "the finished episodes differ");
  for (std::size_t k = 0; k < reference.ppo.finished_episodes().size(); ++k) {
    const auto& x = run.ppo.finished_episodes()[k];
    const auto& y = reference.ppo.finished_episodes()[k];
    if (x.copy != y.copy || x.timesteps != y.timesteps || x.length != y.length)
      return fail(comm, "finished episode " + std::to_string(k) + " differs (copy, step or length)");
  }
  if (run.ppo.stats().epochs_run != reference.ppo.stats().epochs_run) return fail(comm, "epochs differ");
  // A different shard count is a different run: the check above is not vacuous.
  rl::PpoConfig c1 = config();
  c1.shards = 1;
  dist::SingleProcess other;
  Vec v([](Index) { return Reacher(env::PlanarReacher{}, 30); }, kGlobalCopies, 1);
  env::NormalizeObservation<Vec> o(v);
  Normalized e(o, 0.99);
  rl::MlpActorCritic<double> p(v.morphology());
  std::mt19937_64 rng(5);
  p.reset(rng);
  rl::Ppo plain(e, p, c1, 11, other);
  for (int i = 0; i < kIterations; ++i) plain.iterate();
  std::vector<double> pp;
  for (const auto& np : p.parameters()) pp.insert(pp.end(), np.slot->value, np.slot->value + np.size());
  if (!(worst_relative(pp, ref.params) > 1e-6)) return fail(comm, "1 shard gave the same parameters as 2");
  std::printf("dist_ppo_test: equivalence ok\n");
  return 0;
}

int fault(dist::Communicator& comm, bool kill) {
  Run run(kGlobalCopies / 2, comm, 5);
  for (int i = 0; i < kIterations; ++i) {
    if (comm.rank() == 1 && i == 1) {
      if (kill) raise(SIGKILL);
      throw ValueError("an injected fault in iteration 2");
    }
    run.ppo.iterate();
  }
  return fail(comm, "the fault did not end the run");
}

}  // namespace

int main(int argc, char** argv) {
  dist::MpiSession mpi(argc, argv);
  dist::Communicator& comm = mpi.communicator();
  const std::string mode = argc > 1 ? argv[1] : "equivalence";
  return mpi.run([&] {
    if (mode == "equivalence") return equivalence(comm);
    if (mode == "throw" || mode == "kill") return fault(comm, mode == "kill");
    return fail(comm, "unknown mode '" + mode + "' (equivalence, throw, kill)");
  });
}
