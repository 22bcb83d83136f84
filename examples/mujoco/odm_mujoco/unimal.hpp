// Unimal bodies (MetaMorph's Unimal-100 MJCF) on locomotion over flat terrain, variable terrain
// or obstacles (world_config.hpp, docs/design/0054-unimal-worlds.md), simulated as MetaMorph
// simulates them (agrimgupta92/metamorph: envs/modules/agent.py, floor.py, tasks/unimal.py,
// wrappers/hfield.py, config.py; docs/design/0042-bodies-as-published.md).
//
// MetaMorph does not load a Unimal file as it is: it keeps the body, motors and sensors and
// rewrites the rest, and so do we, on the text (mjcf_text.hpp): njmax 1000 and nconmax 200;
// filterparent enabled (a limb never collides with its parent); the default geom class condim 3
// and friction 0.7 0.1 0.1; the file's <contact> excludes dropped (its merge does not carry
// them); a floor box "floor/0" of half-size 100 x 100 x 1 at the origin (configs/ft.yaml, the
// flat-terrain training config), taking the default class, whose top face (z = 1) is the ground;
// the torso lifted by that terrain height; its 9 tracking cameras and 2 fixed ones. Every body
// (torso/0 and each limb/N) is one token with MetaMorph's 52 features in its order (config.py
// PROPRIOCEPTIVE_OBS_TYPES): a 30-value limb part and two 11-value joint slots, slot 0 for
// limbx/N and slot 1 for limby/N. Bodies are padded to 12 tokens (24 action slots) with masks;
// the flat observation and action hold the present cells only, in token order
// (docs/design/0018-unimal.md), then the 1410 values of the height patch (height_patch.hpp; 0 on
// flat ground). On VT and obstacles the floor box gives way to the world's geometry (world_xml)
// and the fall threshold uses the ground under the torso.
// Reward: torso x velocity. Reset: every qpos and qvel += U(-0.005, 0.005). Terminated when the
// torso's height above the ground, rounded to 3 decimals, is at most 0.5 (0.3 on VT) x (its
// height in the file minus the floor offset 0.2). 1000 steps of 4 x the file's timestep (0.005 s).
#pragma once

#include <mujoco/mujoco.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <filesystem>
#include <functional>
#include <initializer_list>
#include <limits>
#include <string>
#include <vector>

#include "odm_mujoco/height_map.hpp"
#include "odm_mujoco/height_patch.hpp"
#include "odm_mujoco/mjcf_text.hpp"
#include "odm_mujoco/mujoco_env.hpp"
#include "odm_mujoco/world_config.hpp"

namespace odm::mujoco {

constexpr Index kUnimalMaxLimbs = 12;
constexpr Index kUnimalLimbFeatures = 30;
constexpr Index kUnimalJointFeatures = 11;
constexpr Index kUnimalFeatures = kUnimalLimbFeatures + 2 * kUnimalJointFeatures;  // 52

// MetaMorph's settings for the flat-terrain ("Floor") locomotion task: metamorph/config.py, with
// configs/ft.yaml (the config its README trains with) over it for TERRAIN.SIZE and ENV.MODULES.
namespace metamorph {
constexpr int kNjmax = 1000;                          // XML.NJMAX
constexpr int kNconmax = 200;                         // XML.NCONMAX
constexpr int kGeomCondim = 3;                        // XML.GEOM_CONDIM
constexpr const char* kGeomFriction = "0.7 0.1 0.1";  // XML.GEOM_FRICTION
constexpr double kTerrainHeight = 1.0;                // TERRAIN.SIZE[2]: the floor's top face
constexpr double kFloorOffset = 0.2;                  // TERRAIN.FLOOR_OFFSET
// ENV.STAND_HEIGHT_RATIO (0.5) is WorldConfig's flat_stand_ratio (world_config.hpp).
constexpr double kResetNoise = 5e-3;                  // ENV.RESET_NOISE_SCALE
// utils/camera.py, in the order agent.py adds them: to the torso, then to the world.
constexpr const char* kTorsoCameras =
    "<camera name=\"incline_view\" pos=\"-1 -10 2\" xyaxes=\"1 -0.25 0 0 0.75 2\" "
    "mode=\"trackcom\"/>"
    "<camera name=\"mani_view\" pos=\"-7.65528549 -0.24869655 4.65546087\" "
    "quat=\"0.5949708 0.3811095 -0.38163278 -0.59592086\" mode=\"trackcom\"/>"
    "<camera name=\"obstacle_view\" pos=\"-9 -1.09046514 7.51348819\" "
    "quat=\"0.5953303 0.3934467 -0.37115008 -0.5941626\" mode=\"trackcom\"/>"
    "<camera name=\"ft_view\" pos=\"-4 -6 2\" xyaxes=\"1 -1 0 0 1 2\" mode=\"trackcom\"/>"
    "<camera name=\"vt_view\" pos=\"-1 -7 2\" xyaxes=\"1 -0.25 0 0 0.75 2\" mode=\"trackcom\"/>"
    "<camera name=\"left_view\" pos=\"0 -6 6\" xyaxes=\"1 0 0 0 0.7 0.75\" mode=\"trackcom\"/>"
    "<camera name=\"top_down\" pos=\"0 0 20\" xyaxes=\"1 0 0 0 1 0\" mode=\"trackcom\"/>"
    "<camera name=\"front_view\" pos=\"-6 0 6\" xyaxes=\"0 -1 0 0.7 0 0.75\" mode=\"trackcom\"/>"
    "<camera name=\"rear_view\" pos=\"6 0 6\" xyaxes=\"0 1 0 -0.7 0 0.75\" mode=\"trackcom\"/>";
// The floor, then the two fixed cameras: ft.yaml's ENV.MODULES runs Agent (cameras inserted at
// index 1) before Floor (floor.py: the floor inserted at index 1, ahead of them). Its material
// "grid" is visual only and left out, so a file without that material loads too.
constexpr const char* kFlatFloor =
    "<geom name=\"floor/0\" pos=\"0 0 0\" type=\"box\" size=\"100 100 1\"/>";
constexpr const char* kWorldCameras =
    "<camera name=\"patrol_view\" pos=\"0 -8 5\" xyaxes=\"1 0 0 0 1 2\" mode=\"fixed\" "
    "fovy=\"50\"/>"
    "<camera name=\"tune_camera\" pos=\"6 0 6\" xyaxes=\"0 1 0 -0.7 0 0.75\" mode=\"fixed\"/>";
}  // namespace metamorph

// The Unimal file's text rewritten as MetaMorph rewrites it (see the top of this file). Values
// the rewrite reads or replaces are parsed strictly: a bad one is named with its allowed range.
// The world's geometry as MJCF: the floor (flat), the height field "floor/0" over the corridor
// (vt), or a flat corridor floor with the obstacle boxes (obstacles), then the boundary walls.
// Heights, positions and sizes that change per episode are written into the model at reset
// (UnimalTask::build_world); here the boxes are parked out of reach, 100 m below the floor.
struct WorldXml {
  std::string asset;  // into <asset>
  std::string world;  // into <worldbody>
};

namespace detail {
inline std::string xml_numbers(std::initializer_list<double> v) {
  std::string out;
  for (double d : v) {
    char buf[32];
    out += (out.empty() ? "" : " ") + std::string(buf, std::to_chars(buf, buf + sizeof buf, d).ptr);
  }
  return out;
}
inline std::string box(const std::string& name, std::initializer_list<double> pos,
                       std::initializer_list<double> size) {
  return "<geom name=\"" + name + "\" type=\"box\" pos=\"" + xml_numbers(pos) + "\" size=\"" +
         xml_numbers(size) + "\"/>";
}
// The four walls around the corridor x in [xa, xb], y in [-w, w] (terrain.py
// create_boundary_walls: 1 m thick, z from -1 to 3).
inline std::string walls(double xa, double xb, double w) {
  const double t = kWallHalfThickness, zc = (kWallTop - 1) / 2, hz = (kWallTop + 1) / 2;
  return box("boundary/front", {xb + t, 0, zc}, {t, w + 2 * t, hz}) +
         box("boundary/back", {xa - t, 0, zc}, {t, w + 2 * t, hz}) +
         box("boundary/left", {(xa + xb) / 2, w + t, zc}, {(xb - xa) / 2, t, hz}) +
         box("boundary/right", {(xa + xb) / 2, -(w + t), zc}, {(xb - xa) / 2, t, hz});
}
}  // namespace detail

// The height field's elevation scale: the highest a VT feature can reach.
inline double vt_elevation(const VtConfig& c) {
  return kGroundHeight + std::max({c.bump_height.hi, (c.step_count / 2 - 1) * c.step_height,
                                   c.rugged_clip.hi, 0.1});
}
constexpr int kVtHfieldBase = 1;  // m of solid under the height field's lowest point
// How many flat stretches a VT corridor can have: one per feature that fits, the first and the
// last. Each is a box (MetaMorph's floor/N segments): a body on a box costs MuJoCo a fraction
// of what the height field's prisms cost (docs/design/0054).
inline int vt_flat_boxes(const VtConfig& c) {
  const double shortest = 2 * (c.flat_length.lo + std::min(c.bump_length.lo, c.step_length.lo));
  return int(c.length / shortest) + 2;
}

inline WorldXml world_xml(const WorldConfig& w) {
  using detail::box;
  using detail::xml_numbers;
  if (w.kind == WorldKind::flat) return {"", metamorph::kFlatFloor};
  if (w.kind == WorldKind::vt) {
    const VtConfig& c = w.vt;
    HeightMap map;
    size_vt_map(c, map);
    const double xa = -c.start_flat, xb = c.length - c.start_flat;
    std::string world = "<geom name=\"terrain\" type=\"hfield\" hfield=\"terrain\" pos=\"" +
                        xml_numbers({(xa + xb) / 2, 0, 0}) + "\"/>";
    for (int i = 0; i < vt_flat_boxes(c); ++i)
      world += box("floor/" + std::to_string(i), {0, 0, -100}, {0.5, 0.5, 0.5});
    return {"<hfield name=\"terrain\" nrow=\"" + std::to_string(map.rows) + "\" ncol=\"" +
                std::to_string(map.cols) + "\" size=\"" +
                xml_numbers({c.length / 2, c.half_width, vt_elevation(c), double(kVtHfieldBase)}) +
                "\"/>",
            world + detail::walls(xa, xb, c.half_width)};
  }
  const ObstacleConfig& c = w.obstacles;
  const double xa = -c.start_flat, xb = c.length - c.start_flat;
  std::string world = box("floor/0", {(xa + xb) / 2, 0, 0}, {c.length / 2, c.half_width, 1}) +
                      detail::walls(xa, xb, c.half_width);
  for (int i = 0; i < c.count; ++i)
    world += box("obstacle/" + std::to_string(i), {0, 0, -100}, {0.5, 0.5, 0.5});
  return {"", world};
}

inline std::string metamorph_unimal_xml(std::string x, const std::string& source,
                                        const WorldConfig& world_config = {}) {
  const WorldXml wx = world_xml(world_config);
  namespace m = mjcf;
  const std::string where = source;
  auto es = m::scan(x, where);
  auto rescan = [&] { es = m::scan(x, where); };
  auto fail = [&](const std::string& what) {
    throw ValueError("odm::mujoco: unimal '" + where + "' " + what);
  };
  if (es[0].parent != -1 || es[0].name != "mujoco")
    fail("has root element <" + es[0].name + ">, not <mujoco>");
  for (std::size_t i = 1; i < es.size(); ++i)
    if (es[i].parent == -1) fail("has a second root element <" + es[i].name + ">");
  if (m::child(es, 0, "worldbody") < 0) fail("has no <worldbody> element");

  for (int c; (c = m::child(es, 0, "contact")) >= 0; rescan())  // the merge drops excludes
    x.erase(es[std::size_t(c)].open_begin,
            es[std::size_t(c)].close_end - es[std::size_t(c)].open_begin);

  if (const int s = m::child(es, 0, "size"); s >= 0) {
    for (const char* field : {"njmax", "nconmax", "nstack"})
      if (auto v = m::get(x, es[std::size_t(s)], field, where))
        m::whole_number(*v, std::string("<size> ") + field, -1, std::numeric_limits<int>::max(),
                        where);
    m::set(x, es[std::size_t(s)], "njmax", std::to_string(metamorph::kNjmax), where);
    rescan();
    m::set(x, es[std::size_t(s)], "nconmax", std::to_string(metamorph::kNconmax), where);
  } else {
    m::insert_first(x, es[0],
                    "<size njmax=\"" + std::to_string(metamorph::kNjmax) + "\" nconmax=\"" +
                        std::to_string(metamorph::kNconmax) + "\"/>");
  }
  rescan();

  const std::string flag = "<flag filterparent=\"enable\"/>";
  if (const int o = m::child(es, 0, "option"); o < 0) {
    m::insert_first(x, es[0], "<option>" + flag + "</option>");
  } else if (const int f = m::child(es, o, "flag"); f < 0) {
    m::insert_first(x, es[std::size_t(o)], flag);
  } else {
    m::set(x, es[std::size_t(f)], "filterparent", "enable", where);
  }
  rescan();

  const std::string condim = std::to_string(metamorph::kGeomCondim);
  const std::string geom =
      "<geom condim=\"" + condim + "\" friction=\"" + metamorph::kGeomFriction + "\"/>";
  if (const int d = m::child(es, 0, "default"); d < 0) {
    m::insert_first(x, es[0], "<default>" + geom + "</default>");
  } else if (const int g = m::child(es, d, "geom"); g < 0) {
    m::insert_first(x, es[std::size_t(d)], geom);
  } else {
    m::set(x, es[std::size_t(g)], "condim", condim, where);
    rescan();
    m::set(x, es[std::size_t(m::child(es, d, "geom"))], "friction", metamorph::kGeomFriction,
           where);
  }
  rescan();

  const int w = m::child(es, 0, "worldbody");
  int torso = -1;
  for (std::size_t i = 0; i < es.size() && torso < 0; ++i)
    if (es[i].parent == w && es[i].name == "body" && m::get(x, es[i], "name", where) == "torso/0")
      torso = int(i);
  if (torso < 0) fail("has no <body name=\"torso/0\"> in <worldbody>");
  std::vector<double> pos = {0, 0, 0};
  if (auto v = m::get(x, es[std::size_t(torso)], "pos", where))
    pos = m::numbers(*v, 3, "torso/0 pos", where);
  std::string lifted;
  for (int i = 0; i < 3; ++i) {
    char buf[32];
    const double p = i == 2 ? pos[2] + metamorph::kTerrainHeight : pos[std::size_t(i)];
    lifted +=
        std::string(i ? " " : "") + std::string(buf, std::to_chars(buf, buf + sizeof buf, p).ptr);
  }
  m::set(x, es[std::size_t(torso)], "pos", lifted, where);
  rescan();
  // The torso's cameras go after its first camera (or first, if it has none).
  const int cam = m::child(es, torso, "camera");
  if (cam >= 0) {
    x.insert(es[std::size_t(cam)].close_end, metamorph::kTorsoCameras);
  } else {
    m::insert_first(x, es[std::size_t(torso)], metamorph::kTorsoCameras);
  }
  rescan();
  // The floor and world cameras after the world's first element (its light), as floor.py and
  // agent.py insert them at index 1 of MetaMorph's template.
  const std::string floor_and_cameras = wx.world + metamorph::kWorldCameras;
  const int first = m::first_child(es, w);
  if (first >= 0 && es[std::size_t(first)].name != "body") {
    x.insert(es[std::size_t(first)].close_end, floor_and_cameras);
  } else {
    m::insert_first(x, es[std::size_t(w)], floor_and_cameras);
  }
  if (!wx.asset.empty()) {
    rescan();
    if (const int a = m::child(es, 0, "asset"); a >= 0) {
      m::insert_first(x, es[std::size_t(a)], wx.asset);
    } else {
      m::insert_first(x, es[0], "<asset>" + wx.asset + "</asset>");
    }
  }
  return x;
}

inline ModelPtr load_unimal_model_from_string(const std::string& xml, const std::string& name,
                                              const WorldConfig& world = {}) {
  world.validate();
  return load_model_from_string(metamorph_unimal_xml(xml, name, world), name);
}

inline ModelPtr load_unimal_model(const std::filesystem::path& file,
                                  const WorldConfig& world = {}) {
  install_handlers();
  if (!std::filesystem::is_regular_file(file))
    throw ValueError("odm::mujoco: cannot load unimal '" + file.string() + "': no such file");
  return load_unimal_model_from_string(read_text_file(file), file.string(), world);
}

class UnimalTask : public Task {
 public:
  explicit UnimalTask(std::string name, WorldConfig world = {}, int frame_skip = 4,
                      Index max_steps = 1000)
      : name_(std::move(name)), world_(std::move(world)), frame_skip_(frame_skip),
        max_steps_(max_steps) {
    world_.validate();
  }

  int frame_skip() const override { return frame_skip_; }
  Index max_steps() const override { return max_steps_; }
  bool rewrites_model() const override { return world_.kind != WorldKind::flat; }
  void attach_model(mjModel* m) override { own_model_ = m; }

  env::Morphology morphology(const mjModel* m) override {
    auto fail = [&](const std::string& what) {
      throw ValueError("odm::mujoco: unimal '" + name_ + "': " + what);
    };
    limbs_ = m->nbody - 1;
    if (limbs_ < 1) fail("has no body");
    if (limbs_ > kUnimalMaxLimbs)
      fail("has " + std::to_string(limbs_) + " bodies, more than " +
           std::to_string(kUnimalMaxLimbs));
    torso_ = 1;
    joint_slot_.assign(std::size_t(limbs_) * 2, -1);
    gear_of_joint_.assign(std::size_t(m->njnt), 0.0);
    for (int b = 1; b < m->nbody; ++b) {
      if (m->body_geomnum[b] < 1) fail("body '" + body_name(m, b) + "' has no geom");
      for (int j = m->body_jntadr[b]; j < m->body_jntadr[b] + m->body_jntnum[b]; ++j) {
        if (m->jnt_type[j] == mjJNT_FREE && b == torso_) continue;
        const std::string jn = joint_name(m, j);
        const int slot = jn.rfind("limbx/", 0) == 0 ? 0 : jn.rfind("limby/", 0) == 0 ? 1 : -1;
        if (m->jnt_type[j] != mjJNT_HINGE || slot < 0)
          fail("joint '" + jn + "' is not a hinge named limbx/N or limby/N");
        int& cell = joint_slot_[std::size_t(2 * (b - 1) + slot)];
        if (cell >= 0)
          fail("body '" + body_name(m, b) + "' has two " + jn.substr(0, 5) + " joints");
        cell = j;
      }
    }
    env::Morphology mo;
    mo.name = name_;
    mo.joints = kUnimalMaxLimbs;
    mo.obs_per_joint = kUnimalFeatures;
    mo.act_per_joint = 2;
    mo.extero = kPatchSize;  // 1410 on every task: zeros on flat ground
    mo.obs_mask.setConstant(mo.joints, mo.obs_per_joint, false);
    mo.act_mask.setConstant(mo.joints, 2, false);
    for (Index k = 0; k < kUnimalMaxLimbs; ++k) {
      if (k < limbs_) {
        const int b = int(k) + 1;
        mo.parent.push_back(m->body_parentid[b] > 0 ? Index(m->body_parentid[b] - 1) : -1);
        mo.joint_names.push_back(body_name(m, b));
        mo.obs_mask.row(k).head(kUnimalLimbFeatures).setConstant(true);
        for (int s = 0; s < 2; ++s)
          if (joint_slot_[std::size_t(2 * k + s)] >= 0)
            mo.obs_mask.row(k)
                .segment(kUnimalLimbFeatures + s * kUnimalJointFeatures, kUnimalJointFeatures)
                .setConstant(true);
      } else {
        mo.parent.push_back(-1);
        mo.joint_names.push_back("padding/" + std::to_string(k));
      }
    }
    for (Index k = 0; k < mo.joints; ++k)
      for (Index c = 0; c < mo.obs_per_joint; ++c)
        if (mo.obs_mask(k, c)) mo.flat_obs.push_back({env::FlatObsEntry::Source::joint, k, c});
    for (Index i = 0; i < mo.extero; ++i)
      mo.flat_obs.push_back({env::FlatObsEntry::Source::extero, -1, i});
    mo.action_low.resize(m->nu);
    mo.action_high.resize(m->nu);
    for (int a = 0; a < m->nu; ++a) {
      const int j = m->actuator_trntype[a] == mjTRN_JOINT ? m->actuator_trnid[2 * a] : -1;
      int token = -1, slot = -1;
      for (Index k = 0; k < limbs_ && token < 0; ++k)
        for (int s = 0; s < 2; ++s)
          if (j >= 0 && joint_slot_[std::size_t(2 * k + s)] == j) token = int(k), slot = s;
      const char* an = mj_id2name(m, mjOBJ_ACTUATOR, a);
      if (token < 0)
        fail("actuator '" + std::string(an ? an : "?") + "' does not drive a limb joint");
      if (mo.act_mask(token, slot)) fail("two actuators drive joint '" + joint_name(m, j) + "'");
      mo.act_mask(token, slot) = true;
      mo.flat_action.emplace_back(token, slot);
      gear_of_joint_[std::size_t(j)] = m->actuator_gear[6 * a];
      const double inf = std::numeric_limits<double>::infinity();
      mo.action_low[a] = m->actuator_ctrllimited[a] ? m->actuator_ctrlrange[2 * a] : -inf;
      mo.action_high[a] = m->actuator_ctrllimited[a] ? m->actuator_ctrlrange[2 * a + 1] : inf;
    }
    mo.validate();
    entries_ = mo.flat_obs;
    jacp_.assign(std::size_t(3 * m->nv), 0.0);
    jacr_.assign(std::size_t(3 * m->nv), 0.0);
    // agent.py: half of (the torso's height in the file - FLOOR_OFFSET); the loader lifted the
    // torso by the terrain height, which comes off again here.
    const double file_height = m->body_pos[3 * torso_ + 2] - metamorph::kTerrainHeight;
    fall_threshold_ = world_.stand_ratio() * (file_height - metamorph::kFloorOffset);
    attach_world(m);
    return mo;
  }

  void reset(const mjModel* m, mjData* d, Rng& rng) override {
    // A new world first, from a seed of its own drawn from the episode's stream, so that a
    // snapshot carries the world as one number (save_state).
    if (world_.kind != WorldKind::flat) {
      world_seed_ = rng();
      build_world();
    }
    // As MetaMorph's reset_model: every qpos (the free joint's 7 included) and every qvel.
    add_uniform(d->qpos, m->nq, metamorph::kResetNoise, rng);
    add_uniform(d->qvel, m->nv, metamorph::kResetNoise, rng);
  }

  void observe(const mjModel* m, const mjData* d, env::Observation& obs) const override {
    const double torso_x = d->xpos[3 * torso_];
    for (Index k = 0; k < limbs_; ++k) {
      const int b = int(k) + 1;
      double* f = obs.joints.row(k).data();
      // body_xpos with only x made relative to the torso (agent.py get_limb_obs).
      f[0] = d->xpos[3 * b] - torso_x;
      f[1] = d->xpos[3 * b + 1];
      f[2] = d->xpos[3 * b + 2];
      // body_xvelp, body_xvelr as mujoco-py computes them: the body-origin Jacobians times qvel.
      mj_jacBody(m, d, jacp_.data(), jacr_.data(), b);
      for (int i = 0; i < 3; ++i) {
        double vp = 0, vr = 0;
        for (int v = 0; v < m->nv; ++v)
          vp += jacp_[std::size_t(i * m->nv + v)] * d->qvel[v],
              vr += jacr_[std::size_t(i * m->nv + v)] * d->qvel[v];
        f[3 + i] = vp, f[6 + i] = vr;
      }
      for (int i = 0; i < 4; ++i) f[9 + i] = d->xquat[4 * b + i];
      for (int i = 0; i < 3; ++i)
        f[13 + i] = m->body_pos[3 * b + i], f[16 + i] = m->body_ipos[3 * b + i];
      for (int i = 0; i < 4; ++i) f[19 + i] = m->body_iquat[4 * b + i];
      const int g = m->body_geomadr[b];
      for (int i = 0; i < 4; ++i) f[23 + i] = m->geom_quat[4 * g + i];
      f[27] = m->body_mass[b];
      f[28] = m->geom_size[3 * g];
      f[29] = m->geom_size[3 * g + 1];
      for (int s = 0; s < 2; ++s) {
        double* jf = f + kUnimalLimbFeatures + s * kUnimalJointFeatures;
        const int j = joint_slot_[std::size_t(2 * k + s)];
        if (j < 0) {
          for (Index i = 0; i < kUnimalJointFeatures; ++i) jf[i] = 0;
          continue;
        }
        const double lo = m->jnt_range[2 * j], hi = m->jnt_range[2 * j + 1];
        const double q = d->qpos[m->jnt_qposadr[j]];
        jf[0] = hi > lo ? (q - lo) / (hi - lo) : 0.0;
        jf[1] = d->qvel[m->jnt_dofadr[j]];
        for (int i = 0; i < 3; ++i) jf[2 + i] = m->jnt_pos[3 * j + i];
        jf[5] = lo;
        jf[6] = hi;
        for (int i = 0; i < 3; ++i) jf[7 + i] = m->jnt_axis[3 * j + i];
        jf[10] = gear_of_joint_[std::size_t(j)];
      }
    }
    if (world_.kind != WorldKind::flat) {
      const double* xm = d->xmat + 9 * torso_;
      patch_.sample(map_, d->xpos[3 * torso_], d->xpos[3 * torso_ + 1], std::atan2(xm[3], xm[0]),
                    std::span<double>(obs.extero.data(), std::size_t(obs.extero.size())));
    }
    for (std::size_t i = 0; i < entries_.size(); ++i)
      obs.flat[Index(i)] = entries_[i].source == env::FlatObsEntry::Source::joint
                               ? obs.joints(entries_[i].joint, entries_[i].feature)
                               : obs.extero[entries_[i].feature];
  }

  void before_step(const mjModel*, const mjData* d, std::span<const double>) override {
    x_before_ = d->xpos[3 * torso_];
  }
  double reward(const mjModel* m, const mjData* d, std::span<const double>) override {
    return (d->xpos[3 * torso_] - x_before_) / (m->opt.timestep * frame_skip_);
  }
  // TerminateOnFalling: the torso's height above the ground, rounded to 3 decimals as
  // UnimalHeightObs rounds it, at most the fall threshold; on VT and obstacles also
  // TerminateOnTerrainEdge: within edge_margin of a side of the corridor.
  bool terminated(const mjModel*, const mjData* d) const override {
    if (world_.kind != WorldKind::flat) {
      const double margin = world_.kind == WorldKind::vt ? world_.vt.edge_margin
                                                         : world_.obstacles.edge_margin;
      if (-map_.y0 - std::abs(d->xpos[3 * torso_ + 1]) <= margin) return true;
    }
    return torso_height(d) <= fall_threshold_;
  }
  // Above the ground under the torso: the floor's top on flat ground, else the map's cell
  // there, at least 0 (a gap counts as 0, as UnimalHeightObs clips it).
  double torso_height(const mjData* d) const {
    double ground = metamorph::kTerrainHeight;
    if (world_.kind != WorldKind::flat)
      ground = std::max(0.0, map_.read(map_.row_of(d->xpos[3 * torso_ + 1]),
                                       map_.col_of(d->xpos[3 * torso_])));
    return std::nearbyint((d->xpos[3 * torso_ + 2] - ground) * 1000) / 1000;
  }
  double fall_threshold() const { return fall_threshold_; }
  Index limbs() const { return limbs_; }
  const WorldConfig& world() const { return world_; }
  // This episode's world: its seed, its height map (tests may write a known map into it), and
  // the obstacles placed.
  std::uint64_t world_seed() const { return world_seed_; }
  HeightMap& height_map() { return map_; }
  const std::vector<Obstacle>& obstacles() const { return obstacles_; }
  const HeightPatch& patch() const { return patch_; }

  void save_state(io::StateWriter& w) const override {
    if (world_.kind != WorldKind::flat) w.u64("unimal.world_seed", world_seed_);
  }
  void load_state(io::StateReader& r) override {
    if (world_.kind == WorldKind::flat) return;
    world_seed_ = r.u64("unimal.world_seed");
    build_world();
  }

  // Draws this episode's world from world_seed_ into the height map and the private model: the
  // height field's data (vt) or the boxes' places and sizes (obstacles).
  void build_world() {
    Rng rng(world_seed_);
    mjModel* m = own_model_;
    if (world_.kind == WorldKind::vt) {
      generate_vt(world_.vt, rng, map_, flats_);
      // The height field holds the features; under the flat stretches it drops to 0, below
      // their boxes, except at a stretch's first and last column, where it meets a feature.
      const float scale = float(1.0 / vt_elevation(world_.vt));
      float* data = m->hfield_data + m->hfield_adr[hfield_];
      for (std::size_t i = 0; i < map_.h.size(); ++i) data[i] = float(map_.h[i]) * scale;
      for (std::size_t i = 0; i < floor_geoms_.size(); ++i) {
        const int g = floor_geoms_[i];
        double pos[3] = {0, 0, -100}, size[3] = {0.5, 0.5, 0.5};
        if (i < flats_.size()) {
          const FlatStretch f = flats_[i];
          for (int r = 0; r < map_.rows; ++r)
            for (int col = f.begin + 1; col < f.end - 1; ++col) data[r * map_.cols + col] = 0.f;
          // Half a cell over each end: no feature dips below the ground, so the overlap is hidden.
          const double x_a = map_.x0 + (f.begin - 0.5) / kCellsPerMetre;
          const double x_b = map_.x0 + (f.end - 0.5) / kCellsPerMetre;
          pos[0] = (x_a + x_b) / 2, pos[2] = kGroundHeight - 1;
          size[0] = (x_b - x_a) / 2, size[1] = world_.vt.half_width, size[2] = 1;
        }
        for (int k = 0; k < 3; ++k) m->geom_pos[3 * g + k] = pos[k], m->geom_size[3 * g + k] = size[k];
        m->geom_rbound[g] = std::sqrt(size[0] * size[0] + size[1] * size[1] + size[2] * size[2]);
      }
    } else if (world_.kind == WorldKind::obstacles) {
      generate_obstacles(world_.obstacles, rng, map_, grid_, obstacles_);
      const double hz = world_.obstacles.height / 2;
      for (std::size_t i = 0; i < obstacles_.size(); ++i) {
        const Obstacle& o = obstacles_[i];
        const int g = obstacle_geoms_[i];
        const double pos[3] = {o.x, o.y, o.placed ? kGroundHeight + hz : -100.0};
        const double size[3] = {o.placed ? o.hx : 0.5, o.placed ? o.hy : 0.5, o.placed ? hz : 0.5};
        for (int k = 0; k < 3; ++k) m->geom_pos[3 * g + k] = pos[k], m->geom_size[3 * g + k] = size[k];
        // The broad phase reads the bounding sphere: it must follow the new size.
        m->geom_rbound[g] = std::sqrt(size[0] * size[0] + size[1] * size[1] + size[2] * size[2]);
      }
    }
  }

 private:
  // Finds what build_world() writes (the height field, the boxes) and sizes the maps, once.
  void attach_world(const mjModel* m) {
    auto fail = [&](const std::string& what) {
      throw ValueError("odm::mujoco: unimal '" + name_ + "' on " + world_name(world_.kind) +
                       ": " + what);
    };
    if (world_.kind == WorldKind::flat) return;
    if (!own_model_ || own_model_ != m)
      fail("the model is not this copy's own (the environment calls attach_model first)");
    if (world_.kind == WorldKind::vt) {
      size_vt_map(world_.vt, map_);
      hfield_ = mj_name2id(m, mjOBJ_HFIELD, "terrain");
      if (hfield_ < 0) fail("the model has no height field 'terrain' (load it with this world)");
      if (m->hfield_nrow[hfield_] != map_.rows || m->hfield_ncol[hfield_] != map_.cols)
        fail("height field 'terrain' is " + std::to_string(m->hfield_nrow[hfield_]) + " x " +
             std::to_string(m->hfield_ncol[hfield_]) + ", this world needs " +
             std::to_string(map_.rows) + " x " + std::to_string(map_.cols));
      floor_geoms_.assign(std::size_t(vt_flat_boxes(world_.vt)), -1);
      flats_.clear();
      flats_.reserve(floor_geoms_.size());
      for (std::size_t i = 0; i < floor_geoms_.size(); ++i) {
        const std::string n = "floor/" + std::to_string(i);
        floor_geoms_[i] = mj_name2id(m, mjOBJ_GEOM, n.c_str());
        if (floor_geoms_[i] < 0) fail("the model has no geom '" + n + "' (load it with this world)");
      }
    } else {
      size_obstacle_map(world_.obstacles, map_, grid_);
      obstacles_.assign(std::size_t(world_.obstacles.count), Obstacle{});
      obstacle_geoms_.assign(obstacles_.size(), -1);
      for (std::size_t i = 0; i < obstacles_.size(); ++i) {
        const std::string n = "obstacle/" + std::to_string(i);
        obstacle_geoms_[i] = mj_name2id(m, mjOBJ_GEOM, n.c_str());
        if (obstacle_geoms_[i] < 0) fail("the model has no geom '" + n + "' (load it with this world)");
      }
    }
  }

  std::string name_;
  WorldConfig world_;
  mjModel* own_model_ = nullptr;  // the environment's private copy (worlds other than flat)
  HeightMap map_;
  HeightPatch patch_;
  std::vector<char> grid_;  // obstacle placement: cells taken
  std::vector<Obstacle> obstacles_;
  std::vector<int> obstacle_geoms_;
  std::vector<FlatStretch> flats_;  // vt: this episode's flat stretches (capacity: the boxes)
  std::vector<int> floor_geoms_;    // vt: their boxes
  int hfield_ = -1;
  std::uint64_t world_seed_ = 0;
  int frame_skip_;
  Index max_steps_;
  Index limbs_ = 0;
  int torso_ = 1;
  std::vector<int> joint_slot_;        // per (limb, slot): mjModel joint id or -1
  std::vector<double> gear_of_joint_;  // per mjModel joint
  std::vector<env::FlatObsEntry> entries_;
  double fall_threshold_ = 0;
  double x_before_ = 0;
  mutable std::vector<double> jacp_, jacr_;  // 3 x nv each, sized once in morphology()
};

inline MujocoEnv make_unimal_env(const std::filesystem::path& file, const WorldConfig& world = {}) {
  return MujocoEnv(load_unimal_model(file, world),
                   std::make_unique<UnimalTask>(file.stem().string(), world));
}

// Copies share one loaded model on flat ground; on VT and obstacles each copies it (its world
// differs per episode).
inline std::function<MujocoEnv(Index)> unimal_env_factory(const std::filesystem::path& file,
                                                          const WorldConfig& world = {}) {
  ModelPtr model = load_unimal_model(file, world);
  const std::string name = file.stem().string();
  return [model, name, world](Index) {
    return MujocoEnv(model, std::make_unique<UnimalTask>(name, world));
  };
}

}  // namespace odm::mujoco
