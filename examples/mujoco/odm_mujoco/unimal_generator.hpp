// New Unimal-like bodies on demand (issue 18 point 5, docs/design/0073-unimal-generator.md): a
// seeded grower of bodies in DERL's search space (agrimgupta92/derl: config.py BODY, TORSO, LIMB;
// envs/morphology.py; utils/geom.py, sample.py, read for their numbers; the code is ours), written
// as MJCF with the Unimal-100 files' names and structure (torso/0 with a free joint "root",
// capsule limbs limb/N, hinges limbx/N and limby/N, motors named as their joints), so the Unimal
// loader (unimal.hpp) reads a generated file as it reads theirs.
//
// A design is accepted only if, loaded through that loader (MetaMorph's rewrites: filterparent
// on, the floor box), (1) no two of its own geoms touch after mj_forward at the pose in the file,
// and (2) it stands: `stand_steps` zero-action steps of the flat-ground Unimal task from a seeded
// reset never end the episode (torso at most 0.5 x (its height in the file - 0.2) above the
// floor, UnimalTask::terminated) nor diverge. A body that fails draws a new design from the same
// stream; `tries` failures in a row are an error naming the seed, the body and the count.
#pragma once

#include <mujoco/mujoco.h>

#include <algorithm>
#include <array>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <memory>
#include <numbers>
#include <random>
#include <string>
#include <vector>

#include "odm_mujoco/unimal.hpp"

namespace odm::mujoco {

// DERL's ranges (derl/config.py) and the settings of the checks. Lists are DERL's
// sample_from_range lists: start, start + step, ..., stop.
struct GeneratorConfig {
  int min_limbs = 2;    // LIMB.NUM_LIMBS_RANGE starts at 2
  int max_limbs = 10;   // LIMB.MAX_LIMBS; the padding allows 11 (12 tokens with the torso)
  int tries = 100;      // designs drawn per body before giving up
  int stand_steps = 50; // zero-action steps of 4 x 0.005 s (1 s) the body must stay up

  void validate() const {
    auto out = [](const std::string& f, long v, long lo, long hi) {
      if (v < lo || v > hi)
        throw ValueError("odm::mujoco: generator setting " + f + " = " + std::to_string(v) +
                         " is out of range: must be in [" + std::to_string(lo) + ", " +
                         std::to_string(hi) + "]");
    };
    out("min_limbs", min_limbs, 1, kUnimalMaxLimbs - 1);
    out("max_limbs", max_limbs, min_limbs, kUnimalMaxLimbs - 1);
    out("tries", tries, 1, 1000000);
    out("stand_steps", stand_steps, 1, 100000);
  }
};

namespace derl {
constexpr double kTorsoRadius = 0.1;                        // TORSO.HEAD_RADIUS_RANGE
constexpr double kLimbRadius = 0.05;                        // LIMB.RADIUS_RANGE
constexpr std::array<double, 3> kLimbHeights = {0.2, 0.3, 0.4};  // LIMB.HEIGHT_RANGE [0.2, 0.4, 0.1]
constexpr std::array<int, 6> kDensities = {500, 600, 700, 800, 900, 1000};  // *.DENSITY_RANGE
constexpr std::array<int, 4> kGears = {150, 200, 250, 300};  // BODY.MOTOR_GEAR_RANGE [150, 300, 50]
// BODY.JOINT_ANGLE_LIST, degrees.
constexpr std::array<std::array<int, 2>, 13> kJointRanges = {{{-30, 0}, {0, 30}, {-30, 30},
                                                              {-45, 45}, {-45, 0}, {0, 45},
                                                              {-60, 0}, {0, 60}, {-60, 60},
                                                              {-90, 0}, {0, 90}, {-60, 30},
                                                              {-30, 60}}};
constexpr double kFloorOffset = 0.2;  // BODY.FLOOR_OFFSET: the lowest point's height in the file
constexpr int kGrowAttempts = 50;     // grow_limb: tries per new limb (or pair)
}  // namespace derl

// One limb of a design, in the torso's frame at rest (every body frame is unrotated).
struct GeneratedLimb {
  int parent = -1;                 // limb index, -1 for the torso
  std::array<double, 3> pos{};     // body pos in the parent's frame
  std::array<double, 3> dir{};     // unit direction of the capsule
  double height = 0.2;             // DERL's limb height: the capsule's segment is radius + height
  bool joint_x = false, joint_y = false;
  std::array<int, 2> range_x{}, range_y{};  // degrees
  int gear_x = 0, gear_y = 0;
  int mirror = -1;                 // the other limb of its pair, or -1 (a single limb)
  std::array<double, 3> origin{};  // body origin relative to the torso centre (derived)
};

struct GeneratedDesign {
  int torso_density = 1000, limb_density = 1000;
  std::vector<GeneratedLimb> limbs;  // in growth order: limb/0, limb/1, ...
};

namespace generator_detail {

using V3 = std::array<double, 3>;
inline V3 add(V3 a, V3 b) { return {a[0] + b[0], a[1] + b[1], a[2] + b[2]}; }
inline V3 sub(V3 a, V3 b) { return {a[0] - b[0], a[1] - b[1], a[2] - b[2]}; }
inline V3 mul(V3 a, double s) { return {a[0] * s, a[1] * s, a[2] * s}; }
inline double dot(V3 a, V3 b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
// Two decimals, as DERL's sph2cart rounds every coordinate; never -0.
inline double round_to(double x, double scale) {
  const double r = std::round(x * scale) / scale;
  return r == 0 ? 0.0 : r;
}
inline V3 round2(V3 v) { return {round_to(v[0], 100), round_to(v[1], 100), round_to(v[2], 100)}; }

// An index in [0, n): the engine's output reduced, so the stream means the same on every
// standard library (std::uniform_int_distribution's algorithm is the library's own).
inline int pick(Rng& rng, int n) { return int(rng() % std::uint64_t(n)); }

// Closest distance between segments [p0, p1] and [q0, q1] (clamped parameters).
inline double segment_distance(V3 p0, V3 p1, V3 q0, V3 q1) {
  const V3 u = sub(p1, p0), v = sub(q1, q0), w = sub(p0, q0);
  const double a = dot(u, u), b = dot(u, v), c = dot(v, v), d = dot(u, w), e = dot(v, w);
  const double den = a * c - b * b;
  double s = den > 1e-12 ? std::clamp((b * e - c * d) / den, 0.0, 1.0) : 0.0;
  double t = c > 1e-12 ? std::clamp((b * s + e) / c, 0.0, 1.0) : 0.0;
  s = a > 1e-12 ? std::clamp((b * t - d) / a, 0.0, 1.0) : 0.0;
  const V3 gap = sub(add(p0, mul(u, s)), add(q0, mul(v, t)));
  return std::sqrt(dot(gap, gap));
}

// A place a limb can grow from: the torso's centre, or a limb's middle or end (DERL's growth
// sites). `mirror` is the same site on the limb's mirror image, or -1.
struct GrowthSite {
  int limb = -1;  // -1: the torso
  V3 pos{};       // in that body's frame
  bool middle = false;
  int mirror = -1;
};

// The segment of a limb (or the torso's centre, as a zero-length one) in the torso's frame.
struct CapsuleSegment {
  V3 a, b;
  double radius;
};
inline CapsuleSegment segment_of(const GeneratedDesign& g, int limb) {
  if (limb < 0) return {{0, 0, 0}, {0, 0, 0}, derl::kTorsoRadius};
  const GeneratedLimb& l = g.limbs[std::size_t(limb)];
  return {l.origin, add(l.origin, round2(mul(l.dir, derl::kLimbRadius + l.height))),
          derl::kLimbRadius};
}

// Whether the new limb would touch any geom other than its parent's, with 1 cm to spare for the
// rounding of positions: a cheap pre-check while growing, so most designs reach the MuJoCo
// check whole. The MuJoCo check after growing decides.
inline bool clear_of_others(const GeneratedDesign& g, int limb) {
  const CapsuleSegment s = segment_of(g, limb);
  const int parent = g.limbs[std::size_t(limb)].parent;
  for (int other = -1; other < limb; ++other) {
    if (other == parent) continue;
    const CapsuleSegment o = segment_of(g, other);
    if (segment_distance(s.a, s.b, o.a, o.b) < s.radius + o.radius + 0.01) return false;
  }
  return true;
}

inline V3 direction(int theta_deg, int phi_deg) {
  const double t = theta_deg * std::numbers::pi / 180, p = phi_deg * std::numbers::pi / 180;
  return {std::sin(p) * std::cos(t), std::sin(p) * std::sin(t), std::cos(p)};
}

}  // namespace generator_detail

// Grows one design from the stream (DERL's grow_limb, repeated up to a drawn limb count): pick a
// growth site; at a single site grow one limb in the body's plane of symmetry (xz) or a mirrored
// pair out of it, at a mirror site a mirrored pair on the two mirror limbs; orientation theta in
// steps of 45 degrees, phi in {90, 135, 180} (sample_orient: the lower hemisphere); the limb's
// joints (x, y or both), ranges from the joint-angle list and gears drawn per joint; one density
// for the torso and one for all limbs. A new limb must clear every geom but its parent's.
// Returns the design, or one with fewer limbs than `min_limbs` when growing got stuck.
inline GeneratedDesign grow_unimal_design(Rng& rng, const GeneratorConfig& cfg) {
  using namespace generator_detail;
  GeneratedDesign g;
  g.torso_density = derl::kDensities[std::size_t(pick(rng, int(derl::kDensities.size())))];
  g.limb_density = derl::kDensities[std::size_t(pick(rng, int(derl::kDensities.size())))];
  const int target = cfg.min_limbs + pick(rng, cfg.max_limbs - cfg.min_limbs + 1);
  std::vector<GrowthSite> sites = {GrowthSite{}};
  const int thetas = 8;
  const std::array<int, 3> phis = {90, 135, 180};

  auto make_limb = [&](int site, V3 dir, const GeneratedLimb& params) {
    const GrowthSite& s = sites[std::size_t(site)];
    GeneratedLimb l = params;
    l.parent = s.limb;
    l.dir = dir;
    const double parent_r = s.limb < 0 ? derl::kTorsoRadius : derl::kLimbRadius;
    // The body starts on the parent's surface (DERL: site pos + sph2cart(parent radius)).
    l.pos = round2(add(s.pos, mul(l.dir, parent_r)));
    l.origin = s.limb < 0 ? l.pos : add(g.limbs[std::size_t(s.limb)].origin, l.pos);
    return l;
  };
  auto add_sites = [&](int limb, int mirror_limb) {
    const GeneratedLimb& l = g.limbs[std::size_t(limb)];
    const std::size_t first = sites.size();
    sites.push_back({limb, round2(mul(l.dir, derl::kLimbRadius + l.height / 2)), true, -1});
    sites.push_back({limb, round2(mul(l.dir, derl::kLimbRadius + l.height)), false, -1});
    if (mirror_limb >= 0 && mirror_limb < limb) {  // pair the sites with the mirror limb's
      for (std::size_t k = 0; k < 2; ++k)
        for (std::size_t j = 0; j < first; ++j)
          if (sites[j].limb == mirror_limb && sites[j].middle == sites[first + k].middle) {
            sites[j].mirror = int(first + k);
            sites[first + k].mirror = int(j);
          }
    }
  };

  while (int(g.limbs.size()) < target) {
    bool grown = false;
    for (int attempt = 0; attempt < derl::kGrowAttempts && !grown; ++attempt) {
      int site = pick(rng, int(sites.size()));
      if (sites[std::size_t(site)].mirror >= 0)
        site = std::min(site, sites[std::size_t(site)].mirror);  // the pair's first member
      const bool mirror_site = sites[std::size_t(site)].mirror >= 0;
      const int count = mirror_site ? 2 : 1 + pick(rng, 2);
      GeneratedLimb params;
      params.height = derl::kLimbHeights[std::size_t(pick(rng, int(derl::kLimbHeights.size())))];
      const int axes = pick(rng, 3);  // BODY.JOINT_AXIS: x, y, xy
      params.joint_x = axes != 1;
      params.joint_y = axes != 0;
      auto joint_range = [&] { return derl::kJointRanges[std::size_t(pick(rng, 13))]; };
      auto gear = [&] { return derl::kGears[std::size_t(pick(rng, 4))]; };
      if (params.joint_x) params.range_x = joint_range(), params.gear_x = gear();
      if (params.joint_y) params.range_y = joint_range(), params.gear_y = gear();
      int theta = 45 * pick(rng, thetas);
      const int phi = phis[std::size_t(pick(rng, 3))];
      if (phi == 180) theta = 0;  // straight down: theta says nothing
      if (int(g.limbs.size()) + count > target) continue;
      const bool in_plane = theta % 180 == 0 || phi == 180;
      if (!mirror_site && count == 1 && !in_plane) continue;  // a single limb keeps the symmetry
      if (!mirror_site && count == 2 && in_plane) continue;   // a pair on one site: two sides
      if (!mirror_site && count == 2 && theta > 180) theta = 360 - theta;  // one of each pair
      const GrowthSite& s = sites[std::size_t(site)];
      if (s.limb >= 0) {
        const V3 pd = g.limbs[std::size_t(s.limb)].dir, d = direction(theta, phi);
        if (s.middle && dot(pd, d) > 0.999) continue;  // along its parent, inside it
        if (dot(pd, d) < -0.999) continue;             // folded back onto its parent
      }
      const std::size_t before = g.limbs.size();
      const V3 dir = direction(theta, phi);
      g.limbs.push_back(make_limb(site, dir, params));
      if (count == 2) {
        // The mirror image's direction is this one's with y negated, exactly: computed from
        // 360 - theta, sin and cos can differ in the last bit and round a coordinate that sits
        // on a half (0.225) the other way, which would break the symmetry.
        const int other_site = mirror_site ? s.mirror : site;
        g.limbs.push_back(make_limb(other_site, {dir[0], -dir[1], dir[2]}, params));
        g.limbs[before].mirror = int(before + 1);
        g.limbs[before + 1].mirror = int(before);
      }
      bool clear = true;
      for (std::size_t k = before; k < g.limbs.size(); ++k)
        clear = clear && clear_of_others(g, int(k));
      if (!clear) {
        g.limbs.resize(before);
        continue;
      }
      for (std::size_t k = before; k < g.limbs.size(); ++k)
        add_sites(int(k), g.limbs[k].mirror);
      grown = true;
    }
    if (!grown) break;
  }
  return g;
}

namespace generator_detail {
inline std::string num(double v) {
  char buf[32];
  return std::string(buf, std::to_chars(buf, buf + sizeof buf, v == 0 ? 0.0 : v).ptr);
}
inline std::string nums(V3 v) { return num(v[0]) + " " + num(v[1]) + " " + num(v[2]); }

// The joint axes of a limb: the x and y axes of MuJoCo's frame for a capsule given by fromto,
// whose z axis points from the end back to the start (-dir), turned from the world's z by the
// shortest rotation (as DERL's _update_joint_axis reads them from the simulator).
inline std::array<V3, 2> joint_axes(V3 dir) {
  const V3 z = mul(dir, -1.0);
  // Rotation taking (0, 0, 1) to z: axis (0, 0, 1) x z, cos = z[2]. z[2] >= 0 here (the lower
  // hemisphere), so the rotation is never the half turn.
  const V3 k = {-z[1], z[0], 0};
  const double s = std::sqrt(k[0] * k[0] + k[1] * k[1]), c = z[2];
  auto rotate = [&](V3 v) {
    if (s < 1e-12) return v;
    const V3 n = mul(k, 1 / s);
    const V3 cross = {n[1] * v[2] - n[2] * v[1], n[2] * v[0] - n[0] * v[2],
                      n[0] * v[1] - n[1] * v[0]};
    return add(add(mul(v, c), mul(cross, s)), mul(n, dot(n, v) * (1 - c)));
  };
  auto r4 = [](V3 v) { return V3{round_to(v[0], 1e4), round_to(v[1], 1e4), round_to(v[2], 1e4)}; };
  return {r4(rotate({1, 0, 0})), r4(rotate({0, 1, 0}))};
}
}  // namespace generator_detail

// The design as MJCF in the Unimal-100 files' layout: the compiler in degrees, timestep 0.005, the
// joint, site and geom defaults the files use, then torso/0 and the limbs nested as grown, with
// the sites and sensors the files carry (touch sites, growth sites, bottom sites), the motors in
// the order of the joints in the file (as DERL's _align_joints_actuators). The torso's height is
// the lowest geom point's depth plus FLOOR_OFFSET (DERL's set_head_pos reads its bottom sites;
// we take the geoms' own lowest points).
inline std::string unimal_design_mjcf(const GeneratedDesign& g, const std::string& comment = "") {
  using namespace generator_detail;
  const double r = derl::kLimbRadius;
  double lowest = -derl::kTorsoRadius;
  for (int k = 0; k < int(g.limbs.size()); ++k) {
    const CapsuleSegment s = segment_of(g, k);
    lowest = std::min({lowest, s.a[2] - s.radius, s.b[2] - s.radius});
  }
  const double torso_z = round_to(derl::kFloorOffset - lowest, 100);
  std::string x;
  x += "<?xml version='1.0' encoding='UTF-8'?>\n";
  if (!comment.empty()) x += "<!-- " + comment + " -->\n";
  x += "<mujoco model=\"unimal\">\n"
       "  <compiler angle=\"degree\"/>\n"
       "  <size njmax=\"2000\" nconmax=\"500\"/>\n"
       "  <option timestep=\".005\">\n"
       "    <flag filterparent=\"disable\"/>\n"
       "  </option>\n"
       "  <default>\n"
       "    <motor ctrlrange=\"-1 1\" ctrllimited=\"true\"/>\n"
       "    <default class=\"normal_joint\">\n"
       "      <joint type=\"hinge\" damping=\"1\" stiffness=\"1\" armature=\"1\" limited=\"true\" "
       "solimplimit=\"0 0.99 0.01\"/>\n"
       "    </default>\n"
       "    <default class=\"free\">\n"
       "      <joint limited=\"false\" damping=\"0\" armature=\"0\" stiffness=\"0\"/>\n"
       "    </default>\n"
       "    <default class=\"growth_site\"><site size=\"1e-6 1e-6 1e-6\"/></default>\n"
       "    <default class=\"mirror_growth_site\"><site size=\"1e-6 1e-6 1e-6\"/></default>\n"
       "    <default class=\"btm_pos_site\"><site size=\"1e-6 1e-6 1e-6\"/></default>\n"
       "    <default class=\"imu_vel\"><site type=\"box\" size=\"0.05\" rgba=\"1 0 0 1\"/></default>\n"
       "    <default class=\"touch_site\"><site group=\"3\" rgba=\"0 0 1 .3\"/></default>\n"
       "    <geom type=\"capsule\" condim=\"3\" friction=\"0.7 0.1 0.1\" material=\"self\"/>\n"
       "  </default>\n"
       "  <worldbody>\n"
       "    <light diffuse=\"1 1 1\" directional=\"true\" pos=\"0 0 1\" specular=\".1 .1 .1\"/>\n";
  x += "    <body name=\"torso/0\" pos=\"0 0 " + num(torso_z) + "\">\n";
  x += "      <joint name=\"root\" type=\"free\" class=\"free\"/>\n"
       "      <site name=\"root\" class=\"imu_vel\"/>\n"
       "      <geom name=\"torso/0\" type=\"sphere\" size=\"" + num(derl::kTorsoRadius) +
       "\" condim=\"3\" density=\"" + std::to_string(g.torso_density) + "\"/>\n"
       "      <camera name=\"side\" pos=\"0 -7 2\" xyaxes=\"1 0 0 0 1 2\" mode=\"trackcom\"/>\n"
       "      <site name=\"torso/0\" class=\"growth_site\" pos=\"0 0 0\"/>\n"
       "      <site name=\"torso/btm_pos/0\" class=\"btm_pos_site\" pos=\"0 0 -" +
       num(derl::kTorsoRadius) + "\"/>\n"
       "      <site name=\"torso/touch/0\" class=\"touch_site\" size=\"" +
       num(round_to(derl::kTorsoRadius + 0.01, 100)) + "\"/>\n";
  std::vector<int> joint_order;  // limb index per joint, x before y, in file order
  std::string motors, touches = "    <touch name=\"torso/0\" site=\"torso/touch/0\"/>\n";
  // Depth first, children in growth order: the nesting MuJoCo then numbers bodies by.
  auto write = [&](auto&& self, int limb, const std::string& indent) -> void {
    const GeneratedLimb& l = g.limbs[std::size_t(limb)];
    const std::string n = std::to_string(limb);
    const V3 end = round2(mul(l.dir, r + l.height));
    const std::string fromto = "0 0 0 " + nums(end);
    const auto axes = joint_axes(l.dir);
    const std::string site_class = l.mirror >= 0 ? "mirror_growth_site" : "growth_site";
    x += indent + "<body name=\"limb/" + n + "\" pos=\"" + nums(l.pos) + "\">\n";
    const std::string jpos = nums(round2(mul(l.dir, -r)));  // on the parent's surface
    auto joint = [&](char axis, std::array<int, 2> range, V3 ax, int gear) {
      const std::string jn = std::string("limb") + axis + "/" + n;
      x += indent + "  <joint name=\"" + jn + "\" type=\"hinge\" class=\"normal_joint\" range=\"" +
           std::to_string(range[0]) + " " + std::to_string(range[1]) + "\" pos=\"" + jpos +
           "\" axis=\"" + nums(ax) + "\"/>\n";
      motors += "    <motor joint=\"" + jn + "\" gear=\"" + std::to_string(gear) + "\" name=\"" +
                jn + "\"/>\n";
    };
    if (l.joint_x) joint('x', l.range_x, axes[0], l.gear_x);
    if (l.joint_y) joint('y', l.range_y, axes[1], l.gear_y);
    x += indent + "  <geom name=\"limb/" + n + "\" type=\"capsule\" fromto=\"" + fromto +
         "\" size=\"" + num(r) + "\" density=\"" + std::to_string(g.limb_density) + "\"/>\n";
    x += indent + "  <site name=\"limb/mid/" + n + "\" class=\"" + site_class + "\" pos=\"" +
         nums(round2(mul(l.dir, r + l.height / 2))) + "\"/>\n";
    x += indent + "  <site name=\"limb/btm/" + n + "\" class=\"" + site_class + "\" pos=\"" +
         nums(end) + "\"/>\n";
    x += indent + "  <site name=\"limb/btm_pos/" + n + "\" class=\"btm_pos_site\" pos=\"" +
         nums(round2(mul(l.dir, 2 * r + l.height))) + "\"/>\n";
    x += indent + "  <site name=\"limb/touch/" + n + "\" class=\"touch_site\" size=\"" +
         num(round_to(r + 0.01, 100)) + "\" fromto=\"" + fromto + "\" type=\"capsule\"/>\n";
    touches += "    <touch name=\"limb/" + n + "\" site=\"limb/touch/" + n + "\"/>\n";
    for (int c = 0; c < int(g.limbs.size()); ++c)
      if (g.limbs[std::size_t(c)].parent == limb) self(self, c, indent + "  ");
    x += indent + "</body>\n";
  };
  for (int c = 0; c < int(g.limbs.size()); ++c)
    if (g.limbs[std::size_t(c)].parent < 0) write(write, c, "      ");
  x += "    </body>\n  </worldbody>\n  <actuator>\n" + motors + "  </actuator>\n";
  x += "  <sensor>\n"
       "    <accelerometer name=\"torso_accel\" site=\"root\"/>\n"
       "    <gyro name=\"torso_gyro\" site=\"root\"/>\n"
       "    <velocimeter name=\"torso_vel\" site=\"root\"/>\n"
       "    <subtreeangmom name=\"unimal_am\" body=\"torso/0\"/>\n" +
       touches + "  </sensor>\n";
  x += "  <asset>\n    <material name=\"self\" rgba=\".7 .5 .3 1\"/>\n  </asset>\n</mujoco>\n";
  return x;
}

// The metadata file beside it, as the Unimal-100 metadata/*.json: dof, limb count and the
// mirror pairs.
inline std::string unimal_design_metadata(const GeneratedDesign& g) {
  int dof = 0;
  std::string pairs;
  for (int k = 0; k < int(g.limbs.size()); ++k) {
    const GeneratedLimb& l = g.limbs[std::size_t(k)];
    dof += int(l.joint_x) + int(l.joint_y);
    if (l.mirror > k)
      pairs += std::string(pairs.empty() ? "" : ", ") + "[" + std::to_string(k) + ", " +
               std::to_string(l.mirror) + "]";
  }
  return "{\n  \"dof\": " + std::to_string(dof) + ",\n  \"num_limbs\": " +
         std::to_string(g.limbs.size()) + ",\n  \"symmetric_limbs\": [" + pairs + "]\n}\n";
}

// Why a design was refused, or empty when it is accepted.
struct DesignVerdict {
  std::string reason;
  bool ok() const { return reason.empty(); }
};

// The two checks on the MJCF text, through the Unimal loader: contacts between the body's own
// geoms after mj_forward at the file's pose, then `stand_steps` zero-action steps of the flat
// Unimal task from reset(reset_seed).
inline DesignVerdict check_unimal_design(const std::string& xml, const std::string& name,
                                         int stand_steps, std::uint64_t reset_seed) {
  ModelPtr model = load_unimal_model_from_string(xml, name);
  const mjModel* m = model.get();
  {
    std::unique_ptr<mjData, DataDeleter> d(mj_makeData(m));
    if (!d) throw ValueError("odm::mujoco: generator: mj_makeData failed for '" + name + "'");
    mj_forward(m, d.get());
    for (int i = 0; i < d->ncon; ++i) {
      const int g1 = d->contact[i].geom1, g2 = d->contact[i].geom2;
      if (m->geom_bodyid[g1] > 0 && m->geom_bodyid[g2] > 0) {
        const char* a = mj_id2name(m, mjOBJ_GEOM, g1);
        const char* b = mj_id2name(m, mjOBJ_GEOM, g2);
        return {"self-collision at rest: geoms '" + std::string(a ? a : "?") + "' and '" +
                std::string(b ? b : "?") + "' touch"};
      }
    }
  }
  MujocoEnv env(model, std::make_unique<UnimalTask>(name));
  env.reset(reset_seed);
  const std::vector<double> zero(std::size_t(m->nu), 0.0);
  const auto& task = static_cast<const UnimalTask&>(env.task());
  for (int t = 0; t < stand_steps; ++t) {
    const env::Step& s = env.step(zero);
    if (s.diverged) return {"diverged at step " + std::to_string(t + 1) + " of the stand test"};
    if (s.terminated)
      return {"cannot stand: the torso fell to " +
              generator_detail::num(task.torso_height(env.data())) + " above the floor (at most " +
              generator_detail::num(generator_detail::round_to(task.fall_threshold(), 1000)) + " ends an episode) at zero-action step " +
              std::to_string(t + 1) + " of " + std::to_string(stand_steps)};
  }
  return {};
}

struct GeneratedUnimal {
  std::string name;      // file stem: "gen-<seed>-<body>"
  std::string xml;       // the MJCF
  std::string metadata;  // the JSON
  int tries = 0;         // designs drawn, the accepted one included
  // Why the others were refused: grew too few limbs, touched themselves, could not stand (or
  // diverged standing).
  int refused_small = 0, refused_collision = 0, refused_stand = 0;
  GeneratedDesign design;
};

// Body `index` of the batch of `seed`: its own stream (seed_seq of the seed's two halves and the
// index: the same numbers on every standard library), designs drawn until one passes both checks.
inline GeneratedUnimal generate_unimal(std::uint64_t seed, int index, const GeneratorConfig& cfg) {
  cfg.validate();
  std::seed_seq seq{std::uint32_t(seed), std::uint32_t(seed >> 32), std::uint32_t(index)};
  Rng rng(seq);
  GeneratedUnimal out;
  char idx[16];
  std::snprintf(idx, sizeof idx, "%04d", index);
  out.name = "gen-" + std::to_string(seed) + "-" + idx;
  std::string last;
  for (int t = 1; t <= cfg.tries; ++t) {
    GeneratedDesign g = grow_unimal_design(rng, cfg);
    const std::uint64_t reset_seed = rng();
    if (int(g.limbs.size()) < cfg.min_limbs) {
      last = "grew " + std::to_string(g.limbs.size()) + " limbs, fewer than min_limbs " +
             std::to_string(cfg.min_limbs);
      ++out.refused_small;
      continue;
    }
    const std::string xml = unimal_design_mjcf(
        g, "odm generate: seed " + std::to_string(seed) + ", body " + std::to_string(index) +
               ", try " + std::to_string(t));
    const DesignVerdict v = check_unimal_design(xml, out.name, cfg.stand_steps, reset_seed);
    if (!v.ok()) {
      last = v.reason;
      ++(v.reason.rfind("self-collision", 0) == 0 ? out.refused_collision : out.refused_stand);
      continue;
    }
    out.xml = xml;
    out.metadata = unimal_design_metadata(g);
    out.tries = t;
    out.design = std::move(g);
    return out;
  }
  throw ValueError("odm::mujoco: generator seed " + std::to_string(seed) + " gave no valid body " +
                   std::to_string(index) + " in " + std::to_string(cfg.tries) +
                   " tries (the last: " + last + ")");
}

}  // namespace odm::mujoco
