// MuJoCo snapshots (MujocoEnv::save_snapshot/load_snapshot): a copy restored into a freshly
// loaded environment continues bit for bit, for every Gymnasium body (Euler and RK4, contacts,
// contact forces in the observation and reward) and a Unimal body (its start height lives in the
// task); so does a VectorEnv of copies. Another body's snapshot is refused by name.
// Physics states (odm/env/physics_state.hpp, D4RL's infos/qpos and qvel): a fresh copy set to a
// state recorded as datasets store it (float32, the collector's own function) gives the recorded
// observation back.
#include <gtest/gtest.h>

#include "support/error_of.hpp"

#include <bit>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <functional>
#include <string>
#include <vector>

#include "odm/env/physics_state.hpp"
#include "odm/env/vector_env.hpp"
#include "odm_mujoco/bodies.hpp"
#include "odm_mujoco/unimal.hpp"

namespace odm::mujoco {
namespace {

std::vector<double> action_at(int t, Index na) {
  std::vector<double> a(static_cast<std::size_t>(na));
  for (Index i = 0; i < na; ++i) a[std::size_t(i)] = 0.9 * std::sin(0.37 * t + 1.3 * double(i));
  return a;
}

// The next `steps` steps: observation, reward and flags; an ended episode restarts with seed t.
std::vector<double> trace(MujocoEnv& env, int from, int steps) {
  std::vector<double> out;
  const Index na = env.morphology().flat_action_size();
  for (int t = from; t < from + steps; ++t) {
    const env::Step& s = env.step(action_at(t, na));
    out.insert(out.end(), s.observation.flat.data(), s.observation.flat.data() + s.observation.flat.size());
    out.push_back(s.reward);
    out.push_back(s.terminated);
    out.push_back(s.truncated);
    if (s.done()) env.reset(std::uint64_t(t));
  }
  return out;
}

bool bit_equal(const std::vector<double>& a, const std::vector<double>& b) {
  return a.size() == b.size() && std::memcmp(a.data(), b.data(), a.size() * sizeof(double)) == 0;
}

void expect_restores(MujocoEnv a, MujocoEnv b, int before) {
  a.reset(3);
  trace(a, 0, before);
  io::StateWriter w;
  a.save_snapshot(w);
  const std::vector<double> want = trace(a, before, 60);
  b.reset(77);  // somewhere else first
  trace(b, 0, 5);
  io::StateReader r(w.data(), "snapshot");
  b.load_snapshot(r);
  r.finish();
  EXPECT_TRUE(bit_equal(trace(b, before, 60), want));
}

TEST(MujocoSnapshot, EveryGymBodyContinuesBitForBit) {
  for (const char* name : gym_task_names()) {
    SCOPED_TRACE(name);
    expect_restores(make_gym_env(name), make_gym_env(name), 23);
    expect_restores(make_gym_env(name), make_gym_env(name), 0);  // straight after reset
  }
}

TEST(MujocoSnapshot, UnimalBodyContinuesBitForBit) {
  const std::filesystem::path file = std::filesystem::path(ODM_DATA_DIR) /
                                     "unimal-100/xml/floor-1409-0-12-01-12-30-07.xml";
  if (!std::filesystem::exists(file))
    GTEST_SKIP() << "no " << file << " (configure with -DODM_DATA_DIR=<folder holding unimal-100/>)";
  expect_restores(make_unimal_env(file), make_unimal_env(file), 31);
}

TEST(MujocoSnapshot, VectorEnvOfCopiesContinuesBitForBit) {
  env::VectorEnv<MujocoEnv> a(gym_env_factory("ant"), 3, 2), b(gym_env_factory("ant"), 3, 1);
  RowMatrix<double> act(3, 8);
  auto run = [&](env::VectorEnv<MujocoEnv>& v, int from, int steps) {
    std::vector<double> out;
    for (int t = from; t < from + steps; ++t) {
      for (Index i = 0; i < act.size(); ++i) act.data()[i] = std::cos(0.21 * t + double(i));
      v.step(act);
      out.insert(out.end(), v.flat_observations().data(),
                 v.flat_observations().data() + v.flat_observations().size());
      out.insert(out.end(), v.rewards().data(), v.rewards().data() + v.rewards().size());
    }
    return out;
  };
  a.reset(5);
  run(a, 0, 40);
  io::StateWriter w;
  a.save_snapshot(w);
  const std::vector<double> want = run(a, 40, 80);
  io::StateReader r(w.data(), "snapshot");
  b.load_snapshot(r);
  r.finish();
  EXPECT_TRUE(bit_equal(run(b, 40, 80), want));
}

// Overwrites the first 8-byte value of a named field in a snapshot stream.
std::string patched(std::string data, const std::string& field, std::uint64_t bits) {
  const std::size_t at = data.find(field);
  EXPECT_NE(at, std::string::npos) << field;
  std::size_t v = at + field.size() + 1;  // after the name and the kind byte
  if (data[at + field.size()] == 'D') v += 8;  // a vector: skip its count
  for (int i = 0; i < 8; ++i) data[v + std::size_t(i)] = char((bits >> (8 * i)) & 0xff);
  return data;
}

// Well-formed fields with hostile values: refused by name, never loaded as something else (MuJoCo
// itself would reset a NaN state silently during the replay).
TEST(MujocoSnapshot, HostileValuesAreRefused) {
  MujocoEnv a = make_gym_env("hopper");
  a.reset(1);
  trace(a, 0, 10);
  io::StateWriter w;
  a.save_snapshot(w);
  auto error_of = [](const std::string& data) {
    MujocoEnv b = make_gym_env("hopper");
    io::StateReader r(data, "snapshot");
    return test::error_of<ValueError>([&] { b.load_snapshot(r); });
  };
  EXPECT_EQ(error_of(patched(w.data(), "mujoco.qpos", std::bit_cast<std::uint64_t>(std::nan("")))),
            "snapshot: the snapshot of 'hopper' holds a NaN, infinity or value beyond mjMAXVAL");
  EXPECT_EQ(error_of(patched(w.data(), "mujoco.qvel", std::bit_cast<std::uint64_t>(1e20))),
            "snapshot: the snapshot of 'hopper' holds a NaN, infinity or value beyond mjMAXVAL");
  EXPECT_EQ(error_of(patched(w.data(), "mujoco.steps", ~std::uint64_t(0))),
            "snapshot: field 'mujoco.steps' is 18446744073709551615, outside [0, 999]");
  EXPECT_EQ(error_of(patched(w.data(), "mujoco.call", 7)),
            "snapshot: field 'mujoco.call' is 7, not 1 (reset) or 2 (step)");
  EXPECT_EQ(error_of(w.data()), test::kNoError);  // the control: unpatched, it loads
}

TEST(MujocoSnapshot, AnotherBodyIsRefusedByName) {
  MujocoEnv hopper = make_gym_env("hopper"), ant = make_gym_env("ant");
  hopper.reset(0);
  io::StateWriter w;
  hopper.save_snapshot(w);
  io::StateReader r(w.data(), "snapshot");
  try {
    ant.load_snapshot(r);
    FAIL() << "no error";
  } catch (const ValueError& e) {
    EXPECT_STREQ(e.what(), "snapshot: a snapshot of body 'hopper', this copy is 'ant'");
  }
  MujocoEnv fresh = make_gym_env("hopper");
  EXPECT_THROW(fresh.save_snapshot(w), UsageError);  // not inside an episode
}

// Rows as odm collect stores them: each copy's observation before a step, in float32, and the
// physics state it was made in; `steps` steps of 2 copies, episodes restarting inside.
struct Recorded {
  std::vector<std::vector<float>> obs, qpos, qvel;
};
Recorded record(const std::function<MujocoEnv(Index)>& make, int steps) {
  env::VectorEnv<MujocoEnv> v(make, 2, 1);
  static_assert(env::VectorWithPhysicsState<env::VectorEnv<MujocoEnv>>);
  const env::PhysicsSize ps = env::physics_size_of(v);
  std::vector<double> scratch(std::size_t(ps.positions + ps.velocities));
  RowMatrix<double> act(2, v.morphology().flat_action_size());
  Recorded r;
  v.reset(11);
  for (int t = 0; t < steps; ++t) {
    for (Index c = 0; c < 2; ++c) {
      const auto& o = v.flat_observations();
      r.obs.emplace_back(o.cols());
      for (Index j = 0; j < o.cols(); ++j) r.obs.back()[std::size_t(j)] = float(o(c, j));
      r.qpos.emplace_back(std::size_t(ps.positions));
      r.qvel.emplace_back(std::size_t(ps.velocities));
      env::physics_state_as_float(v, c, scratch, r.qpos.back().data(), r.qvel.back().data());
    }
    for (Index i = 0; i < act.size(); ++i) act.data()[i] = 0.9 * std::sin(0.37 * t + 1.3 * double(i));
    v.step(act);
  }
  return r;
}

// hopper, halfcheetah, walker2d and swimmer observe qpos and qvel alone: every row's observation
// comes back exactly from its stored float32 state (hopper and walker2d fall: episodes restart).
TEST(MujocoPhysicsState, StoredStateGivesTheStoredObservationBack) {
  for (const char* name : {"hopper", "halfcheetah", "walker2d", "swimmer"}) {
    SCOPED_TRACE(name);
    const Recorded r = record(gym_env_factory(name), 400);
    MujocoEnv e = make_gym_env(name);
    e.reset(5);
    for (std::size_t row = 0; row < r.obs.size(); ++row) {
      const std::vector<double> q(r.qpos[row].begin(), r.qpos[row].end()), v(r.qvel[row].begin(), r.qvel[row].end());
      const env::Observation& o = e.set_physics_state(q, v);
      std::vector<float> got(std::size_t(o.flat.size()));
      for (Index j = 0; j < o.flat.size(); ++j) got[std::size_t(j)] = float(o.flat[j]);
      ASSERT_EQ(got, r.obs[row]) << "row " << row;
    }
  }
}

// Every body, a Unimal one included (not the ragdoll, below): at an episode's start (where the observation follows
// mj_forward, not mj_step) the state read from a copy sets another copy to the same observation,
// bit for bit. Elsewhere bodies that observe body positions differ by the last substep's motion
// (mujoco_env.hpp), as Gym's set_state does.
TEST(MujocoPhysicsState, ResetStateSetsTheSameObservationOnEveryBody) {
  std::vector<std::pair<std::string, std::function<MujocoEnv()>>> bodies;
  for (const char* name : gym_task_names())  // not the ragdoll: its observation holds the
    if (std::string(name) != "ragdoll")     // target and limb strengths, task state beside qpos, qvel
      bodies.emplace_back(name, [name] { return make_gym_env(name); });
  const std::filesystem::path file = std::filesystem::path(ODM_DATA_DIR) /
                                     "unimal-100/xml/floor-1409-0-12-01-12-30-07.xml";
  if (std::filesystem::exists(file)) bodies.emplace_back("unimal", [file] { return make_unimal_env(file); });
  for (auto& [name, make] : bodies) {
    SCOPED_TRACE(name);
    MujocoEnv a = make(), b = make();
    const env::Observation& first = a.reset(21);
    const std::vector<double> want(first.flat.data(), first.flat.data() + first.flat.size());
    const env::PhysicsSize ps = a.physics_size();
    std::vector<double> q(std::size_t(ps.positions)), v(std::size_t(ps.velocities));
    a.physics_state(q, v);
    b.reset(3);  // another state first (a reset: ctrl and the solver's warm start as a's, which
                 // ant's and humanoid's contact forces depend on besides qpos and qvel)
    const env::Observation& o = b.set_physics_state(q, v);
    EXPECT_TRUE(bit_equal(std::vector<double>(o.flat.data(), o.flat.data() + o.flat.size()), want));
  }
}

TEST(MujocoPhysicsState, BadStatesAreRefusedByName) {
  MujocoEnv e = make_gym_env("hopper");
  std::vector<double> q(6, 0.0), v(6, 0.0), short_q(5, 0.0);
  EXPECT_EQ(test::error_of<UsageError>([&] { e.set_physics_state(q, v); }),
            "odm::mujoco::MujocoEnv 'hopper': set_physics_state: call reset(seed) first");
  e.reset(0);
  EXPECT_EQ(test::error_of<ShapeError>([&] { e.set_physics_state(short_q, v); }),
            "odm::mujoco::MujocoEnv 'hopper': set_physics_state: qpos has 5 entries and qvel 6, the model has "
            "nq = 6, nv = 6");
  v[2] = std::nan("");
  EXPECT_EQ(test::error_of<ValueError>([&] { e.set_physics_state(q, v); }),
            "odm::mujoco::MujocoEnv 'hopper': set_physics_state: qvel[2] is nan (must be finite, at most mjMAXVAL)");
  v[2] = 0;
  q[1] = 1.25;
  EXPECT_DOUBLE_EQ(e.set_physics_state(q, v).flat[0], 1.25);  // hopper observes qpos[1:]
}

}  // namespace
}  // namespace odm::mujoco
