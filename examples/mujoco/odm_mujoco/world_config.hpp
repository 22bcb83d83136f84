// The worlds a Unimal body can walk in, and every parameter that shapes them: MetaMorph's three
// tasks (agrimgupta92/metamorph config.py, configs/ft.yaml, configs/obstacle.yaml,
// envs/modules/terrain.py and objects.py; docs/design/0054-unimal-worlds.md).
//
//   flat       the flat-terrain floor (what unimal.hpp loaded before worlds existed)
//   vt         variable terrain: a corridor of flat stretches and height-field features (sine
//              bumps, steps up and down, rugged squares), a new one every episode
//   obstacles  a flat corridor with boxes placed at random, new places every episode
//
// Ranges are MetaMorph's [start, stop, step] lists, both ends included (utils/sample.py
// sample_from_range). Every field is checked by validate(), and set_world_field() changes one by
// its name ("vt.bump_height=0.6:1.2:0.1"), so a bad value is refused naming the field, the value
// and what is allowed.
#pragma once

#include <charconv>
#include <cmath>
#include <cstdio>
#include <string>
#include <string_view>
#include <vector>

#include "odm/core/error.hpp"

namespace odm::mujoco {

enum class WorldKind { flat, vt, obstacles };

inline const char* world_name(WorldKind k) {
  return k == WorldKind::flat ? "flat" : k == WorldKind::vt ? "vt" : "obstacles";
}
inline WorldKind world_kind(std::string_view name) {
  if (name == "flat" || name == "ft") return WorldKind::flat;
  if (name == "vt") return WorldKind::vt;
  if (name == "obstacles" || name == "obstacle") return WorldKind::obstacles;
  throw ValueError("odm::mujoco: unknown task '" + std::string(name) +
                   "': expected flat, vt or obstacles");
}

// A value drawn uniformly from {lo, lo + step, ..., hi} (hi always included, as MetaMorph's
// sample_from_range appends its stop). lo == hi is a fixed value.
struct ValueRange {
  double lo = 0, hi = 0, step = 0;
  // How many values the list holds.
  int count() const {
    if (hi <= lo || step <= 0) return 1;
    int n = 0;
    while (lo + n * step < hi - 1e-9) ++n;
    return n + 1;
  }
  // The i-th value, rounded to 2 decimals as MetaMorph rounds its lists.
  double value(int i) const {
    if (i >= count() - 1) return hi;
    return std::nearbyint((lo + i * step) * 100) / 100;
  }
};

// Cells per metre of the height map (MetaMorph's HFIELD.NUM_DIVS). Fixed: the exteroception
// patch is defined in cells, so a change would change the observation's meaning.
constexpr int kCellsPerMetre = 10;
// What a height sample beyond the map and its walls reads (HFIELD.GAP_DEPTH).
constexpr double kGapDepth = -10;
// The ground's height: the top face of MetaMorph's floor (TERRAIN.SIZE[2]).
constexpr double kGroundHeight = 1.0;
// Boundary walls (terrain.py create_boundary_walls): 1 m thick (WALL_LENGTH 0.5 is a half
// size), their boxes span z in [-1, 3], so their tops read 3 in the height map.
constexpr double kWallHalfThickness = 0.5;
constexpr double kWallTop = 3.0;

// Variable terrain (MetaMorph's Terrain module, create_corridor). Lengths are half-lengths, as
// MetaMorph samples them (a segment covers twice its sampled length).
struct VtConfig {
  double length = 50;       // m along x: 2 x TERRAIN.SIZE[0]
  double half_width = 20;   // m: TERRAIN.SIZE[1]; the corridor spans y in [-20, 20]
  double start_flat = 2;    // half-length of the first flat stretch (TERRAIN.START_FLAT)
  ValueRange flat_length{1, 3, 1};    // flat stretches between features (ours: 0054)
  bool bumps = true, steps = true, rugged = true;  // TERRAIN.TYPES
  ValueRange bump_length{4, 8, 4};    // HFIELD_LENGTH_RANGE, for bumps and rugged squares
  ValueRange bump_height{0.6, 1.2, 0.1};  // CURVE_HEIGHT_RANGE: one sine bump, 0 to this
  double step_height = 0.2;               // STEP_HEIGHT
  int step_count = 8;                     // NUM_STEPS: 4 levels up and back down
  ValueRange step_length{12, 16, 4};      // STEP_LENGTH_RANGE
  ValueRange rugged_clip{0.2, 0.3, 0.1};  // RUGGED_SQUARE_CLIP_RANGE: the plateau height
  ValueRange rugged_band{10, 19, 1};      // rows (cells) per band of one wave (range(10, 20))
  ValueRange rugged_half_periods{10, 15, 5};  // f in {10, 15}: the wave over [0, f pi]
  double stand_ratio = 0.3;  // ends when the torso's height <= this x its start height
  double edge_margin = 1;    // ends within this of a side edge (TerminateOnTerrainEdge)
};

// Obstacles (configs/obstacle.yaml with the Objects module, add_obstacles).
struct ObstacleConfig {
  double length = 100;      // 2 x TERRAIN.SIZE[0] = 2 x 50
  double half_width = 20;   // TERRAIN.SIZE[1]
  double start_flat = 3;    // TERRAIN.START_FLAT: the corridor starts 3 m behind the origin
  int count = 50;           // OBJECT.NUM_OBSTACLES
  ValueRange half_length{0.5, 1.0, 0.1};  // OBSTACLE_LEN_RANGE: a box's half size along x
  ValueRange half_width_box{0.5, 1.0, 0.1};  // OBSTACLE_WIDTH_RANGE: along y
  double height = 2;        // m above the ground (ours; 0054: MetaMorph's map reads 2)
  double end_margin = 6;    // m kept free at each end (PLACEMENT_BUFFER_LEN 3 x 2, as placed)
  int tries = 10;           // placements tried per box (place_on_grid); a box that finds none
                            // is left out, as MetaMorph leaves it out
  double stand_ratio = 0.5;
  double edge_margin = 1;
};

struct WorldConfig {
  WorldKind kind = WorldKind::flat;
  double flat_stand_ratio = 0.5;  // ENV.STAND_HEIGHT_RATIO
  VtConfig vt;
  ObstacleConfig obstacles;

  double stand_ratio() const {
    return kind == WorldKind::vt          ? vt.stand_ratio
           : kind == WorldKind::obstacles ? obstacles.stand_ratio
                                          : flat_stand_ratio;
  }
  void validate() const;
};

namespace detail {
inline std::string num(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%g", v);
  return b;
}
[[noreturn]] inline void bad_field(const std::string& field, const std::string& value,
                                   const std::string& allowed) {
  throw ValueError("odm::mujoco: world setting " + field + " = " + value +
                   " is out of range: " + allowed);
}
inline void check(const std::string& field, double v, double lo, double hi) {
  if (!(std::isfinite(v) && v >= lo && v <= hi))
    bad_field(field, num(v), "must be in [" + num(lo) + ", " + num(hi) + "]");
}
inline void check(const std::string& field, const ValueRange& r, double lo, double hi) {
  const std::string v = num(r.lo) + ":" + num(r.hi) + ":" + num(r.step);
  if (!(std::isfinite(r.lo) && std::isfinite(r.hi) && std::isfinite(r.step)))
    bad_field(field, v, "must be finite");
  if (r.lo < lo || r.hi > hi || r.lo > r.hi)
    bad_field(field, v, "needs " + num(lo) + " <= low <= high <= " + num(hi));
  if (r.hi > r.lo && !(r.step > 0)) bad_field(field, v, "needs a positive step");
  if (r.hi > r.lo && (r.hi - r.lo) / r.step > 1000)
    bad_field(field, v, "has more than 1000 values");
}
}  // namespace detail

inline void WorldConfig::validate() const {
  using detail::check;
  check("flat.stand_ratio", flat_stand_ratio, 0.0, 1.0);
  const VtConfig& v = vt;
  check("vt.length", v.length, 10, 400);
  check("vt.half_width", v.half_width, 3, 100);
  check("vt.start_flat", v.start_flat, 0.5, v.length / 4);
  check("vt.flat_length", v.flat_length, 0.5, 50);
  if (!v.bumps && !v.steps && !v.rugged)
    detail::bad_field("vt.kinds", "none", "needs at least one of bumps, steps, rugged");
  check("vt.bump_length", v.bump_length, 0.5, 50);
  check("vt.bump_height", v.bump_height, 0.0, 5);
  check("vt.step_height", v.step_height, 0.0, 1);
  check("vt.step_count", double(v.step_count), 2, 40);
  if (v.step_count % 2 != 0)
    detail::bad_field("vt.step_count", std::to_string(v.step_count), "must be even");
  check("vt.step_length", v.step_length, 0.5, 50);
  check("vt.rugged_clip", v.rugged_clip, 0.0, 2);
  check("vt.rugged_band", v.rugged_band, 1, 200);
  check("vt.rugged_half_periods", v.rugged_half_periods, 1, 100);
  check("vt.stand_ratio", v.stand_ratio, 0.0, 1.0);
  check("vt.edge_margin", v.edge_margin, 0.0, v.half_width / 2);
  const ObstacleConfig& o = obstacles;
  check("obstacles.length", o.length, 10, 400);
  check("obstacles.half_width", o.half_width, 3, 100);
  check("obstacles.start_flat", o.start_flat, 0.5, o.length / 4);
  check("obstacles.count", double(o.count), 0, 500);
  check("obstacles.half_length", o.half_length, 0.05, 5);
  check("obstacles.half_width_box", o.half_width_box, 0.05, 5);
  check("obstacles.height", o.height, 0.05, 10);
  check("obstacles.end_margin", o.end_margin, 0.0, o.length / 4);
  check("obstacles.tries", double(o.tries), 1, 1000);
  check("obstacles.stand_ratio", o.stand_ratio, 0.0, 1.0);
  check("obstacles.edge_margin", o.edge_margin, 0.0, o.half_width / 2);
}

// Sets one field by name from text: "vt.bump_height" = "0.6:1.2:0.1" (a range; "0.8" alone is
// a fixed value), "vt.steps" = "0" or "1", "obstacles.count" = "20". Refuses unknown names and
// malformed numbers naming them; ranges are checked by validate().
inline void set_world_field(WorldConfig& c, std::string_view field, std::string_view text) {
  const std::string f(field), t(text);
  auto number = [&](std::string_view s) {
    double v = 0;
    const auto r = std::from_chars(s.data(), s.data() + s.size(), v);
    if (s.empty() || r.ec != std::errc() || r.ptr != s.data() + s.size() || !std::isfinite(v))
      throw ValueError("odm::mujoco: world setting " + f + " = '" + t + "' is not a number");
    return v;
  };
  auto range = [&](ValueRange& r) {
    std::vector<double> parts;
    std::size_t at = 0;
    for (;;) {
      const std::size_t colon = text.find(':', at);
      parts.push_back(number(text.substr(at, colon == std::string_view::npos ? colon : colon - at)));
      if (colon == std::string_view::npos) break;
      at = colon + 1;
    }
    if (parts.size() == 1) r = {parts[0], parts[0], 0};
    else if (parts.size() == 3) r = {parts[0], parts[1], parts[2]};
    else
      throw ValueError("odm::mujoco: world setting " + f + " = '" + t +
                       "': expected low:high:step or one value");
  };
  auto whole = [&](int& i) {
    const double v = number(text);
    if (v != std::floor(v) || std::abs(v) > 1e6)
      throw ValueError("odm::mujoco: world setting " + f + " = '" + t + "' is not a whole number");
    i = int(v);
  };
  auto flag = [&](bool& b) {
    if (text != "0" && text != "1")
      throw ValueError("odm::mujoco: world setting " + f + " = '" + t + "': expected 0 or 1");
    b = text == "1";
  };
  VtConfig& v = c.vt;
  ObstacleConfig& o = c.obstacles;
  if (field == "flat.stand_ratio") c.flat_stand_ratio = number(text);
  else if (field == "vt.length") v.length = number(text);
  else if (field == "vt.half_width") v.half_width = number(text);
  else if (field == "vt.start_flat") v.start_flat = number(text);
  else if (field == "vt.flat_length") range(v.flat_length);
  else if (field == "vt.bumps") flag(v.bumps);
  else if (field == "vt.steps") flag(v.steps);
  else if (field == "vt.rugged") flag(v.rugged);
  else if (field == "vt.bump_length") range(v.bump_length);
  else if (field == "vt.bump_height") range(v.bump_height);
  else if (field == "vt.step_height") v.step_height = number(text);
  else if (field == "vt.step_count") whole(v.step_count);
  else if (field == "vt.step_length") range(v.step_length);
  else if (field == "vt.rugged_clip") range(v.rugged_clip);
  else if (field == "vt.rugged_band") range(v.rugged_band);
  else if (field == "vt.rugged_half_periods") range(v.rugged_half_periods);
  else if (field == "vt.stand_ratio") v.stand_ratio = number(text);
  else if (field == "vt.edge_margin") v.edge_margin = number(text);
  else if (field == "obstacles.length") o.length = number(text);
  else if (field == "obstacles.half_width") o.half_width = number(text);
  else if (field == "obstacles.start_flat") o.start_flat = number(text);
  else if (field == "obstacles.count") whole(o.count);
  else if (field == "obstacles.half_length") range(o.half_length);
  else if (field == "obstacles.half_width_box") range(o.half_width_box);
  else if (field == "obstacles.height") o.height = number(text);
  else if (field == "obstacles.end_margin") o.end_margin = number(text);
  else if (field == "obstacles.tries") whole(o.tries);
  else if (field == "obstacles.stand_ratio") o.stand_ratio = number(text);
  else if (field == "obstacles.edge_margin") o.edge_margin = number(text);
  else
    throw ValueError("odm::mujoco: unknown world setting '" + f +
                     "' (docs/design/0054-unimal-worlds.md lists them)");
}

// A task name with optional settings: "vt", "vt:bump_height=0.6:1.2:0.1,steps=0". Field names
// after the colon are within the task's group ("bump_height" means "vt.bump_height").
inline WorldConfig parse_world(std::string_view spec) {
  WorldConfig c;
  const std::size_t colon = spec.find(':');
  c.kind = world_kind(spec.substr(0, colon));
  if (colon != std::string_view::npos) {
    std::string_view rest = spec.substr(colon + 1);
    while (!rest.empty()) {
      const std::size_t comma = rest.find(',');
      const std::string_view item = rest.substr(0, comma);
      const std::size_t eq = item.find('=');
      if (eq == std::string_view::npos)
        throw ValueError("odm::mujoco: task setting '" + std::string(item) +
                         "' is not name=value");
      set_world_field(c, std::string(world_name(c.kind)) + "." + std::string(item.substr(0, eq)),
                      item.substr(eq + 1));
      rest = comma == std::string_view::npos ? std::string_view() : rest.substr(comma + 1);
    }
  }
  c.validate();
  return c;
}

}  // namespace odm::mujoco
