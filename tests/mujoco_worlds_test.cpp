// Unimal worlds (docs/design/0054): variable terrain and obstacles drawn per episode from a seed,
// the 30 x 47 height patch (x = 1410 on every task), the fall and edge rules on them, settings
// refused by name, determinism over threads, snapshots, and every Unimal-100 body on both worlds.
#include "support/allocation_counter.hpp"  // first: it replaces the allocator

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <random>
#include <string>
#include <vector>

#include "odm/env/vector_env.hpp"
#include "odm_mujoco/unimal.hpp"
#include "support/error_of.hpp"

namespace odm::mujoco {
namespace {

namespace fs = std::filesystem;
const fs::path kUnimalDir = fs::path(ODM_DATA_DIR) / "unimal-100";
const fs::path kBody = kUnimalDir / "xml" / "floor-1409-0-12-01-12-30-07.xml";

#define NEED_BODY()                                                                   \
  if (!fs::exists(kBody))                                                             \
  GTEST_SKIP() << "no " << kBody << " (configure with -DODM_DATA_DIR=<folder holding unimal-100/>)"

WorldConfig world(const char* spec) { return parse_world(spec); }

UnimalTask& unimal_task(MujocoEnv& env) { return dynamic_cast<UnimalTask&>(env.task()); }

bool bit_equal(const std::vector<double>& a, const std::vector<double>& b) {
  return a.size() == b.size() && std::memcmp(a.data(), b.data(), a.size() * sizeof(double)) == 0;
}

TEST(HeightPatch, OffsetsAreMetaMorphs) {
  // MetaMorph's _sample_non_uniform_range(10, 40) and (40, 40), evaluated with numpy.
  const std::vector<int> forward = {-10, -6, -5, -3, -2, -1, 0,  1,  2,  3,  4,  5,  6,  7,  8,
                                    9,   10, 11, 12, 13, 15, 16, 17, 18, 20, 22, 24, 28, 32, 40};
  std::vector<int> lateral = {-40, -32, -28, -24, -22, -20, -18, -17, -16, -15, -13, -12,
                              -11, -10, -9,  -8,  -7,  -6,  -5,  -4,  -3,  -2,  -1,  0,
                              1,   2,   3,   4,   5,   6,   7,   8,   9,   10,  11,  12,
                              13,  15,  16,  17,  18,  20,  22,  24,  28,  32,  40};
  std::reverse(lateral.begin(), lateral.end());  // ours run from the left (+y) to the right
  HeightPatch p;
  EXPECT_EQ(p.forward, forward);
  EXPECT_EQ(p.lateral, lateral);
  EXPECT_EQ(kPatchSize, 1410);
}

TEST(HeightPatch, ReadsAKnownStepAtTheRightCellsAfterATurn) {
  HeightMap map;
  map.resize(-5, -5, 101, 101);  // 10 m x 10 m around the torso at (0, 0)
  for (int r = 0; r < map.rows; ++r)
    for (int c = 0; c < map.cols; ++c) map.at(r, c) = c >= map.col_of(1.0) ? 1.5 : 1.0;
  HeightPatch p;
  std::vector<double> out(kPatchSize);
  // Facing +x: the step is 1 m ahead, whatever the lateral offset.
  p.sample(map, 0.0, 0.0, 0.0, out);
  for (int j = 0; j < kPatchLateral; ++j)
    for (int i = 0; i < kPatchForward; ++i)
      EXPECT_EQ(out[std::size_t(j * kPatchForward + i)], p.forward[std::size_t(i)] >= 10 ? 0.5 : 0.0);
  // Turned left by 90 degrees (facing +y): the step (world x >= 1) lies 1 m or more to the right.
  p.sample(map, 0.0, 0.0, M_PI / 2, out);
  int stepped = 0;
  for (int j = 0; j < kPatchLateral; ++j)
    for (int i = 0; i < kPatchForward; ++i) {
      const double want = p.lateral[std::size_t(j)] <= -10 ? 0.5 : 0.0;
      EXPECT_EQ(out[std::size_t(j * kPatchForward + i)], want) << "lateral " << p.lateral[std::size_t(j)];
      stepped += want > 0;
    }
  EXPECT_EQ(stepped, 14 * kPatchForward);  // the 14 lateral offsets from -10 to -40
  // Beyond the map and its 1 m of walls: the gap depth.
  p.sample(map, 4.9, 0.0, 0.0, out);
  EXPECT_EQ(out[std::size_t(23 * kPatchForward + 29)], kGapDepth - 1.5);  // 4 m ahead of x = 4.9
}

TEST(Worlds, SettingsOutOfRangeAreRefusedByName) {
  auto msg = [](const char* spec) {
    return test::error_of<ValueError>([&] { parse_world(spec); });
  };
  EXPECT_EQ(msg("vt:bump_height=0.6:9:0.1"),
            "odm::mujoco: world setting vt.bump_height = 0.6:9:0.1 is out of range: needs 0 <= "
            "low <= high <= 5");
  EXPECT_EQ(msg("vt:step_count=7"),
            "odm::mujoco: world setting vt.step_count = 7 is out of range: must be even");
  EXPECT_EQ(msg("vt:stand_ratio=1.5"),
            "odm::mujoco: world setting vt.stand_ratio = 1.5 is out of range: must be in [0, 1]");
  EXPECT_EQ(msg("vt:rugged_clip=0.3:0.2:0.1"),
            "odm::mujoco: world setting vt.rugged_clip = 0.3:0.2:0.1 is out of range: needs 0 <= "
            "low <= high <= 2");
  EXPECT_EQ(msg("vt:bumps=0,steps=0,rugged=0"),
            "odm::mujoco: world setting vt.kinds = none is out of range: needs at least one of "
            "bumps, steps, rugged");
  EXPECT_EQ(msg("obstacles:count=-1"),
            "odm::mujoco: world setting obstacles.count = -1 is out of range: must be in [0, 500]");
  EXPECT_EQ(msg("obstacles:half_length=0.5:1:0"),
            "odm::mujoco: world setting obstacles.half_length = 0.5:1:0 is out of range: needs a "
            "positive step");
  EXPECT_EQ(msg("vt:bump_heigth=1"),
            "odm::mujoco: unknown world setting 'vt.bump_heigth' (docs/design/0054-unimal-worlds.md "
            "lists them)");
  EXPECT_EQ(msg("vt:step_height=abc"),
            "odm::mujoco: world setting vt.step_height = 'abc' is not a number");
  EXPECT_EQ(msg("hills"), "odm::mujoco: unknown task 'hills': expected flat, vt or obstacles");
  EXPECT_NO_THROW(parse_world("vt:bump_height=0.8,rugged=0"));
}

TEST(Worlds, VariableTerrainHasMetaMorphsFeatures) {
  const VtConfig c;
  HeightMap a, b;
  size_vt_map(c, a);
  size_vt_map(c, b);
  EXPECT_EQ(a.rows, 401);
  EXPECT_EQ(a.cols, 501);
  std::vector<FlatStretch> flats;
  flats.reserve(std::size_t(vt_flat_boxes(c)));
  std::mt19937_64 r1(7), r2(7), r3(8);
  generate_vt(c, r1, a, flats);
  generate_vt(c, r2, b, flats);
  EXPECT_EQ(a.h, b.h);  // a function of the seed
  generate_vt(c, r3, b, flats);
  EXPECT_NE(a.h, b.h);
  // The first 4 m are flat; nothing rises above the ground by more than the highest bump; the
  // corridor is not flat; steps come in multiples of 0.2 (checked over many worlds).
  bool steps_seen = false, bumps_seen = false, rugged_seen = false;
  for (std::uint64_t seed = 0; seed < 20; ++seed) {
    std::mt19937_64 r(seed);
    generate_vt(c, r, a, flats);
    // The flat stretches: within the capacity, the first from column 0, the last to the end,
    // in order, and flat on the map.
    ASSERT_FALSE(flats.empty());
    EXPECT_LE(flats.size(), std::size_t(vt_flat_boxes(c)));
    EXPECT_EQ(flats.front().begin, 0);
    EXPECT_EQ(flats.back().end, a.cols);
    for (std::size_t i = 0; i < flats.size(); ++i) {
      EXPECT_LT(flats[i].begin, flats[i].end);
      if (i > 0) {
        EXPECT_GT(flats[i].begin, flats[i - 1].end);  // merged when adjacent
      }
      for (int col = flats[i].begin; col < flats[i].end; ++col) EXPECT_EQ(a.at(200, col), 1.0);
    }
    for (int row = 0; row < a.rows; row += 50)
      for (int col = 0; col < 40; ++col) EXPECT_EQ(a.at(row, col), 1.0);
    double top = 0;
    for (double v : a.h) top = std::max(top, v - 1);
    EXPECT_LE(top, 1.2 + 1e-12);
    EXPECT_GT(top, 0.19);
    // Classify columns by their profile along a row and across rows.
    for (int col = 40; col < a.cols; ++col) {
      const double v = a.at(0, col) - 1;
      bool same_across = true;
      for (int row = 0; row < a.rows; row += 7) same_across = same_across && a.at(row, col) == a.at(0, col);
      if (!same_across) rugged_seen = true;
      else if (v > 0.61) bumps_seen = true;
      else if (v > 0 && std::abs(v * 5 - std::nearbyint(v * 5)) < 1e-9 && a.at(0, col + 1) == a.at(0, col))
        steps_seen = true;
    }
  }
  EXPECT_TRUE(bumps_seen);
  EXPECT_TRUE(steps_seen);
  EXPECT_TRUE(rugged_seen);
}

TEST(Worlds, ObstaclesArePlacedApartAndRead) {
  const ObstacleConfig c;
  HeightMap map;
  std::vector<char> grid;
  size_obstacle_map(c, map, grid);
  std::vector<Obstacle> obs(std::size_t(c.count));
  std::mt19937_64 rng(3);
  generate_obstacles(c, rng, map, grid, obs);
  int placed = 0;
  for (std::size_t i = 0; i < obs.size(); ++i) {
    const Obstacle& o = obs[i];
    if (!o.placed) continue;
    ++placed;
    EXPECT_GE(o.hx, 0.5 - 1e-12);
    EXPECT_LE(o.hx, 1.0 + 1e-12);
    EXPECT_GE(o.x - o.hx, -3 + 6 - 1e-9);   // the end margins
    EXPECT_LE(o.x + o.hx, 97 - 6 + 1e-9);
    EXPECT_LE(std::abs(o.y) + o.hy, 20 + 1e-9);
    EXPECT_EQ(map.at(map.row_of(o.y), map.col_of(o.x)), 3.0);  // 2 m above the ground of 1
    for (std::size_t k = 0; k < i; ++k)
      if (obs[k].placed) {
        const bool apart = std::abs(o.x - obs[k].x) >= o.hx + obs[k].hx - 1e-9 ||
                           std::abs(o.y - obs[k].y) >= o.hy + obs[k].hy - 1e-9;
        EXPECT_TRUE(apart) << i << " overlaps " << k;
      }
  }
  EXPECT_GE(placed, 45);  // 10 tries each on a sparse corridor: nearly all fit
  EXPECT_LE(placed, 50);
}

TEST(Worlds, ExteroceptionIs1410OnEveryTask) {
  NEED_BODY();
  std::vector<Index> sizes;
  for (const char* spec : {"flat", "vt", "obstacles"}) {
    SCOPED_TRACE(spec);
    MujocoEnv env = make_unimal_env(kBody, world(spec));
    const auto& mo = env.morphology();
    EXPECT_EQ(mo.extero, 1410);
    sizes.push_back(mo.flat_obs_size());
    const auto& o = env.reset(1);
    EXPECT_EQ(o.extero.size(), 1410);
    // The flat vector ends with the patch.
    for (Index i = 0; i < 1410; ++i) EXPECT_EQ(o.flat[mo.flat_obs_size() - 1410 + i], o.extero[i]);
    if (std::string(spec) == "flat") {
      EXPECT_TRUE((o.extero.array() == 0).all());
    }
  }
  EXPECT_EQ(sizes[0], sizes[1]);
  EXPECT_EQ(sizes[0], sizes[2]);
}

TEST(Worlds, AStepUnderTheBodyReadsBackAfterATurn) {
  NEED_BODY();
  MujocoEnv env = make_unimal_env(kBody, world("vt"));
  env.reset(4);
  UnimalTask& task = unimal_task(env);
  mjData* d = env.data();
  const mjModel* m = env.model();
  // Move the body to the middle of the corridor (the patch then lies inside the map), turn it to
  // face +y (90 degrees about z) and recompute positions.
  d->qpos[0] = 10, d->qpos[1] = 0;
  d->qpos[3] = std::cos(M_PI / 4), d->qpos[4] = 0, d->qpos[5] = 0, d->qpos[6] = std::sin(M_PI / 4);
  mj_forward(m, d);
  // A known map: ground 1, and 0.3 higher from 1 m beyond the torso along world x.
  HeightMap& map = task.height_map();
  const int c0 = map.col_of(d->xpos[3 * 1]);
  for (int r = 0; r < map.rows; ++r)
    for (int c = 0; c < map.cols; ++c) map.at(r, c) = c >= c0 + 10 ? 1.3 : 1.0;
  env::Observation obs;
  obs.resize(env.morphology());
  task.observe(m, d, obs);
  const HeightPatch& p = task.patch();
  for (int j = 0; j < kPatchLateral; ++j)
    for (int i = 0; i < kPatchForward; ++i)
      EXPECT_NEAR(obs.extero[j * kPatchForward + i], p.lateral[std::size_t(j)] <= -10 ? 0.3 : 0.0,
                  1e-12)
          << "cell " << j * kPatchForward + i;
}

TEST(Worlds, VtIsAHeightFieldThatTheBodyStandsOn) {
  NEED_BODY();
  MujocoEnv env = make_unimal_env(kBody, world("vt"));
  const mjModel* m = env.model();
  const int g = mj_name2id(m, mjOBJ_GEOM, "terrain");
  ASSERT_GE(g, 0);
  EXPECT_EQ(m->geom_type[g], mjGEOM_HFIELD);
  EXPECT_EQ(m->nhfield, 1);
  const int floor0 = mj_name2id(m, mjOBJ_GEOM, "floor/0");  // the first flat stretch's box
  ASSERT_GE(floor0, 0);
  for (const char* wall : {"boundary/front", "boundary/back", "boundary/left", "boundary/right"})
    EXPECT_GE(mj_name2id(m, mjOBJ_GEOM, wall), 0) << wall;
  // Fall threshold: 0.3 of the start height on VT, 0.5 on flat ground.
  MujocoEnv flat = make_unimal_env(kBody);
  EXPECT_NEAR(unimal_task(env).fall_threshold() / unimal_task(flat).fall_threshold(), 0.6, 1e-12);
  // Standing still on the start flat, the body rests on its box, as high as on flat ground.
  env.reset(2);
  EXPECT_NEAR(m->geom_pos[3 * floor0 + 0] - m->geom_size[3 * floor0 + 0], -2.05, 1e-12);
  EXPECT_EQ(m->geom_pos[3 * floor0 + 2] + m->geom_size[3 * floor0 + 2], 1.0);
  std::vector<double> zero(std::size_t(env.morphology().flat_action_size()), 0.0);
  for (int t = 0; t < 50; ++t) ASSERT_FALSE(env.step(zero).done());
  const mjData* d = env.data();
  bool touches = false;
  for (int c = 0; c < d->ncon; ++c)
    touches = touches || d->contact[c].geom1 == floor0 || d->contact[c].geom2 == floor0;
  EXPECT_TRUE(touches);
  EXPECT_NEAR(unimal_task(env).torso_height(d), unimal_task(flat).torso_height([&] {
    flat.reset(2);
    for (int t = 0; t < 50; ++t) flat.step(zero);
    return flat.data();
  }()), 1e-4);
}

// Dropped onto a feature, the body lands on the height field at the map's height, not on the
// ground below it.
TEST(Worlds, AFeatureIsSolidWhereTheMapSays) {
  NEED_BODY();
  MujocoEnv env = make_unimal_env(kBody, world("vt:steps=0,rugged=0"));  // bumps only
  env.reset(6);
  UnimalTask& task = unimal_task(env);
  const HeightMap& map = task.height_map();
  int top = 0;
  for (int c = 0; c < map.cols; ++c)
    if (map.h[std::size_t(200 * map.cols + c)] > map.h[std::size_t(200 * map.cols + top)]) top = c;
  const double h = map.h[std::size_t(200 * map.cols + top)];
  ASSERT_GT(h, 1.5);  // a bump of 0.6 m or more
  mjData* d = env.data();
  const mjModel* m = env.model();
  d->qpos[0] = map.x0 + double(top) / kCellsPerMetre;
  d->qpos[1] = 0;
  d->qpos[2] += h - 1;  // its start height above the bump's top
  mj_forward(m, d);
  std::vector<double> zero(std::size_t(env.morphology().flat_action_size()), 0.0);
  const int terrain = mj_name2id(m, mjOBJ_GEOM, "terrain");
  bool touched = false;
  for (int t = 0; t < 40; ++t) {
    env.step(zero);
    for (int c = 0; c < d->ncon; ++c)
      touched = touched || d->contact[c].geom1 == terrain || d->contact[c].geom2 == terrain;
  }
  EXPECT_TRUE(touched);
  EXPECT_GT(d->xpos[3 * 1 + 2], h - 0.3);  // resting on the bump's top, not 0.6 m lower
}

// MuJoCo's height field holds the map cell by cell (rows along +y, columns along +x), and MuJoCo
// reads it so: a body dropped onto rugged squares, whose heights change across the corridor
// too, touches the height field only where the map's surrounding cells put the surface.
// (mj_ray is no judge here: in MuJoCo 2.2.2 it misses the height field's triangles on some rows
// and reports the base, while contacts there are right.)
TEST(Worlds, HeightFieldMatchesTheMapCellByCell) {
  NEED_BODY();
  MujocoEnv env = make_unimal_env(kBody, world("vt:bumps=0,steps=0"));  // rugged squares only
  env.reset(8);
  const HeightMap& map = unimal_task(env).height_map();
  const mjModel* m = env.model();
  mjData* d = env.data();
  const int terrain = mj_name2id(m, mjOBJ_GEOM, "terrain");
  const float* data = m->hfield_data + m->hfield_adr[m->geom_dataid[terrain]];
  const double top = m->hfield_size[4 * m->geom_dataid[terrain] + 2];
  int feature_cells = 0;
  for (int r = 0; r < map.rows; ++r)
    for (int c = 0; c < map.cols; ++c) {
      const double h = map.h[std::size_t(r * map.cols + c)];
      if (h <= 1.0) continue;  // flat ground: under a box, or lowered
      ++feature_cells;
      ASSERT_NEAR(double(data[r * map.cols + c]) * top, h, 1e-6) << r << ", " << c;
    }
  EXPECT_GT(feature_cells, 10000);
  // Drop the body at a few rugged places and check every contact with the height field.
  std::vector<double> zero(std::size_t(env.morphology().flat_action_size()), 0.0);
  int contacts = 0;
  for (int row : {60, 145, 230, 315}) {
    int col = -1;
    for (int c = 0; c < map.cols && col < 0; ++c)
      if (map.h[std::size_t(row * map.cols + c)] > 1.15) col = c + 20;
    ASSERT_GE(col, 0);
    env.reset(8);
    d->qpos[0] = map.x0 + double(col) / kCellsPerMetre;
    d->qpos[1] = map.y0 + double(row) / kCellsPerMetre;
    d->qpos[2] += map.h[std::size_t(row * map.cols + col)] - 1 + 0.1;
    mj_forward(m, d);
    for (int t = 0; t < 30; ++t) {
      if (env.step(zero).done()) break;
      for (int k = 0; k < d->ncon; ++k) {
        const mjContact& con = d->contact[k];
        if (con.geom1 != terrain && con.geom2 != terrain) continue;
        const int c = map.col_of(con.pos[0]), r = map.row_of(con.pos[1]);
        double lo = 1e9, hi = -1e9;
        for (int dr = 0; dr < 2; ++dr)
          for (int dc = 0; dc < 2; ++dc) {
            const double v = double(data[(r + dr) * map.cols + c + dc]) * top;
            lo = std::min(lo, v), hi = std::max(hi, v);
          }
        EXPECT_GE(con.pos[2], lo - 0.02) << "contact at " << con.pos[0] << ", " << con.pos[1];
        EXPECT_LE(con.pos[2], hi + 0.02) << "contact at " << con.pos[0] << ", " << con.pos[1];
        ++contacts;
      }
    }
  }
  EXPECT_GT(contacts, 20);
}

TEST(Worlds, ObstacleBoxesStandWhereTheMapSays) {
  NEED_BODY();
  MujocoEnv env = make_unimal_env(kBody, world("obstacles"));
  env.reset(9);
  const UnimalTask& task = unimal_task(env);
  const mjModel* m = env.model();
  int placed = 0;
  for (std::size_t i = 0; i < task.obstacles().size(); ++i) {
    const Obstacle& o = task.obstacles()[i];
    const int g = mj_name2id(m, mjOBJ_GEOM, ("obstacle/" + std::to_string(i)).c_str());
    ASSERT_GE(g, 0);
    if (!o.placed) {
      EXPECT_EQ(m->geom_pos[3 * g + 2], -100);
      continue;
    }
    ++placed;
    EXPECT_EQ(m->geom_pos[3 * g], o.x);
    EXPECT_EQ(m->geom_size[3 * g], o.hx);
    EXPECT_DOUBLE_EQ(m->geom_pos[3 * g + 2] + m->geom_size[3 * g + 2], 3.0);  // top = map
  }
  EXPECT_GE(placed, 45);
  // Another episode, other places; the same seed, the same places.
  const double x0 = task.obstacles()[0].x;
  env.reset(10);
  EXPECT_NE(task.obstacles()[0].x, x0);
  env.reset(9);
  EXPECT_EQ(task.obstacles()[0].x, x0);
}

// The next steps of a VectorEnv: observations and rewards, for bit comparisons.
std::vector<double> run(env::VectorEnv<MujocoEnv>& v, int from, int steps) {
  std::vector<double> out;
  RowMatrix<double> act(v.size(), v.morphology().flat_action_size());
  for (int t = from; t < from + steps; ++t) {
    for (Index i = 0; i < act.size(); ++i) act.data()[i] = std::cos(0.21 * t + double(i));
    v.step(act);
    out.insert(out.end(), v.flat_observations().data(),
               v.flat_observations().data() + v.flat_observations().size());
    out.insert(out.end(), v.rewards().data(), v.rewards().data() + v.rewards().size());
  }
  return out;
}

TEST(Worlds, SameSeedSameWorldsAndTrajectoriesOnOneAndTwoThreads) {
  NEED_BODY();
  for (const char* spec : {"vt", "obstacles"}) {
    SCOPED_TRACE(spec);
    const auto make = unimal_env_factory(kBody, world(spec));
    env::VectorEnv<MujocoEnv> one(make, 3, 1), two(make, 3, 2), other(make, 3, 2);
    one.reset(11);
    two.reset(11);
    other.reset(12);
    const std::vector<double> a = run(one, 0, 150), b = run(two, 0, 150), c = run(other, 0, 150);
    EXPECT_TRUE(bit_equal(a, b));
    EXPECT_FALSE(bit_equal(a, c));
  }
}

// A snapshot taken on a world resumes bit for bit in a copy that was elsewhere: its world is
// rebuilt from the seed the snapshot carries.
TEST(Worlds, SnapshotsResumeBitForBit) {
  NEED_BODY();
  for (const char* spec : {"vt", "obstacles"}) {
    SCOPED_TRACE(spec);
    MujocoEnv a = make_unimal_env(kBody, world(spec)), b = make_unimal_env(kBody, world(spec));
    const Index na = a.morphology().flat_action_size();
    auto trace = [&](MujocoEnv& e, int from, int steps) {
      std::vector<double> out;
      std::vector<double> act(static_cast<std::size_t>(na));
      for (int t = from; t < from + steps; ++t) {
        for (Index i = 0; i < na; ++i) act[std::size_t(i)] = 0.9 * std::sin(0.37 * t + 1.3 * double(i));
        const env::Step& s = e.step(act);
        out.insert(out.end(), s.observation.flat.data(),
                   s.observation.flat.data() + s.observation.flat.size());
        out.push_back(s.reward);
        out.push_back(s.terminated);
        if (s.done()) e.reset(std::uint64_t(t));
      }
      return out;
    };
    a.reset(3);
    trace(a, 0, 17);
    io::StateWriter w;
    a.save_snapshot(w);
    const std::vector<double> want = trace(a, 17, 60);
    b.reset(77);  // another world first
    trace(b, 0, 5);
    io::StateReader r(w.data(), "snapshot");
    b.load_snapshot(r);
    r.finish();
    EXPECT_TRUE(bit_equal(trace(b, 17, 60), want));
  }
}

// A new world at every reset and the patch at every step, out of storage sized once.
TEST(Worlds, StepsAndResetsDoNotAllocate) {
  NEED_BODY();
  if (!ODM_TEST_COUNTS_MALLOC) GTEST_SKIP() << "malloc is AddressSanitizer's here; counted in release";
  for (const char* spec : {"flat", "vt", "obstacles"}) {
    SCOPED_TRACE(spec);
    MujocoEnv env = make_unimal_env(kBody, world(spec));
    std::vector<double> act(static_cast<std::size_t>(env.morphology().flat_action_size()), 0.0);
    env.reset(0);
    env.step(act);
    long in_steps = 0, in_resets = 0;
    {
      test::AllocationWindow window;
      for (int t = 0; t < 20; ++t)
        if (env.step(act).done()) break;
      in_steps = window.count();
    }
    {
      test::AllocationWindow window;
      for (std::uint64_t s = 1; s < 4; ++s) env.reset(s);
      in_resets = window.count();
    }
    EXPECT_EQ(in_steps, 0);
    EXPECT_EQ(in_resets, 0);
  }
}

TEST(Worlds, EdgeOfTheCorridorEndsTheEpisode) {
  NEED_BODY();
  MujocoEnv env = make_unimal_env(kBody, world("vt"));
  env.reset(1);
  UnimalTask& task = unimal_task(env);
  mjData* d = env.data();
  EXPECT_FALSE(task.terminated(env.model(), d));
  d->xpos[3 * 1 + 1] = 19.2;  // within 1 m of the side at y = 20
  EXPECT_TRUE(task.terminated(env.model(), d));
}

// Every Unimal-100 body loads on VT and obstacles and takes 1000 random steps (new worlds at
// every reset) without MuJoCo diverging. Labelled slow.
TEST(WorldsSlow, EveryUnimalBodyStepsOnBothWorlds) {
  const fs::path dir = kUnimalDir / "xml";
  if (!fs::exists(dir)) GTEST_SKIP() << "no " << dir;
  std::vector<fs::path> files;
  for (const auto& e : fs::directory_iterator(dir))
    if (e.path().extension() == ".xml") files.push_back(e.path());
  std::sort(files.begin(), files.end());
  ASSERT_EQ(files.size(), 100u);
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> u(-1, 1);
  for (const char* spec : {"vt", "obstacles"})
    for (const fs::path& f : files) {
      SCOPED_TRACE(std::string(spec) + " " + f.stem().string());
      MujocoEnv env = make_unimal_env(f, world(spec));
      std::vector<double> act(static_cast<std::size_t>(env.morphology().flat_action_size()));
      env.reset(0);
      int diverged = 0, episodes = 0;
      for (int t = 0; t < 1000; ++t) {
        for (double& a : act) a = u(rng);
        const env::Step& s = env.step(act);
        diverged += s.diverged;
        ASSERT_TRUE(s.observation.flat.allFinite());
        if (s.done()) env.reset(std::uint64_t(t + 1)), ++episodes;
      }
      EXPECT_EQ(diverged, 0) << "episodes " << episodes;
    }
}

}  // namespace
}  // namespace odm::mujoco
