// The height map of a world: absolute ground heights on a grid of 0.1 m cells, what the
// exteroception patch reads and what the MuJoCo height field is made from.
//
// Cell (r, c) is the point (x0 + c / 10, y0 + r / 10): rows run along +y, columns along +x. A
// point belongs to the cell at floor((x - x0) x 10), floor((y - y0) x 10), as MetaMorph's
// pos_to_idx floors it. The map covers the corridor inside its walls; a cell under a wall reads
// the wall's top, one beyond the walls reads kGapDepth (MetaMorph pads its map the same way:
// terrain.py add_padding). Heights are rounded to 3 decimals, as MetaMorph rounds its map.
//
// The generators draw everything from the Rng they are given, in a fixed order, so a world is a
// function of its seed alone (docs/design/0054). They write into storage sized once per task,
// so an episode's new world allocates nothing.
#pragma once

#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

#include "odm_mujoco/world_config.hpp"

namespace odm::mujoco {

struct HeightMap {
  double x0 = 0, y0 = 0;  // the world position of cell (0, 0)
  int rows = 0, cols = 0;
  std::vector<double> h;  // rows x cols, row-major

  void resize(double x_origin, double y_origin, int r, int c) {
    x0 = x_origin, y0 = y_origin, rows = r, cols = c;
    h.assign(std::size_t(r) * std::size_t(c), kGroundHeight);
  }
  int col_of(double x) const { return int(std::floor((x - x0) * kCellsPerMetre)); }
  int row_of(double y) const { return int(std::floor((y - y0) * kCellsPerMetre)); }
  double& at(int r, int c) { return h[std::size_t(r) * std::size_t(cols) + std::size_t(c)]; }
  // Any cell, inside or not: the map, then the walls (1 m of cells around it), then the gap.
  double read(int r, int c) const {
    if (r >= 0 && r < rows && c >= 0 && c < cols)
      return h[std::size_t(r) * std::size_t(cols) + std::size_t(c)];
    constexpr int wall = int(2 * kWallHalfThickness * kCellsPerMetre);
    if (r >= -wall && r < rows + wall && c >= -wall && c < cols + wall) return kWallTop;
    return kGapDepth;
  }
};

namespace detail {
inline int draw_index(int n, std::mt19937_64& rng) {
  return n <= 1 ? 0 : std::uniform_int_distribution<int>(0, n - 1)(rng);
}
inline double draw(const ValueRange& r, std::mt19937_64& rng) { return r.value(draw_index(r.count(), rng)); }
inline int cells(double metres) { return int(std::nearbyint(metres * kCellsPerMetre)); }
// scipy.signal.sawtooth(t, width=0.5): a triangle wave, -1 at t = 0, 1 at t = pi, period 2 pi.
inline double triangle(double t) {
  const double two_pi = 2 * M_PI;
  double u = std::fmod(t, two_pi);
  if (u < 0) u += two_pi;
  return u < M_PI ? -1 + 2 * u / M_PI : 1 - 2 * (u - M_PI) / M_PI;
}
inline double round3(double v) { return std::nearbyint(v * 1000) / 1000; }
// Copies columns [col, col + n) of row `from` into rows [first, last): features that do not
// change across the corridor are computed once.
inline void copy_rows(HeightMap& map, int from, int first, int last, int col, int n) {
  const double* src = &map.at(from, col);
  for (int r = first; r < last; ++r) std::copy_n(src, n, &map.at(r, col));
}
}  // namespace detail

// The corridor of a VT world: x from -start_flat to length - start_flat, y in [-w, w].
inline void size_vt_map(const VtConfig& c, HeightMap& map) {
  map.resize(-c.start_flat, -c.half_width, detail::cells(2 * c.half_width) + 1,
             detail::cells(c.length) + 1);
}

// A run of flat columns [begin, end) of a VT map.
struct FlatStretch {
  int begin = 0, end = 0;
};

// MetaMorph's create_corridor: the first flat stretch, then (a flat stretch, a feature) until the
// corridor is full; a feature that would run past the end is left out (the stretch stays flat).
// Features: one sine bump along x (all rows), steps 0, s, ..., (n/2 - 1) s and back down, or
// rugged squares (bands of rows, each a clipped triangle wave along x). No feature dips below
// the ground. `flats` receives the flat stretches, adjacent ones merged (MetaMorph makes them
// boxes, and so do we: unimal.hpp), within the capacity reserved for them.
inline void generate_vt(const VtConfig& c, std::mt19937_64& rng, HeightMap& map,
                        std::vector<FlatStretch>& flats) {
  using namespace detail;
  std::fill(map.h.begin(), map.h.end(), kGroundHeight);
  int kinds[3], n_kinds = 0;  // TERRAIN.TYPES, in a fixed order
  if (c.bumps) kinds[n_kinds++] = 0;
  if (c.steps) kinds[n_kinds++] = 1;
  if (c.rugged) kinds[n_kinds++] = 2;
  const int limit = map.cols - 1;  // the last column, at the far end
  flats.clear();
  auto flat_to = [&](int from, int to) {
    if (!flats.empty() && flats.back().end == from) flats.back().end = to;
    else if (flats.size() < flats.capacity()) flats.push_back({from, to});
  };
  int end = cells(2 * c.start_flat);
  flat_to(0, end);
  while (end < limit) {
    const int kind = kinds[draw_index(n_kinds, rng)];
    const int flat_end = std::min(limit, end + cells(2 * draw(c.flat_length, rng)));
    flat_to(end, flat_end);  // flat: the ground, nothing to write
    end = flat_end;
    const int n = cells(2 * draw(kind == 1 ? c.step_length : c.bump_length, rng));
    if (end + n > limit) continue;
    if (kind == 0) {
      const double top = draw(c.bump_height, rng);
      for (int k = 0; k < n; ++k)
        map.at(0, end + k) = round3(kGroundHeight + top * std::sin(M_PI * k / std::max(1, n - 1)));
      copy_rows(map, 0, 1, map.rows, end, n);
    } else if (kind == 1) {
      const int half = c.step_count / 2;
      const int unit = n / c.step_count;  // the middle level takes two units and any remainder
      for (int k = 0; k < n; ++k) {
        const int from_start = k / std::max(1, unit), from_end = (n - 1 - k) / std::max(1, unit);
        const int level = std::min({from_start, from_end, half - 1});
        map.at(0, end + k) = round3(kGroundHeight + level * c.step_height);
      }
      copy_rows(map, 0, 1, map.rows, end, n);
    } else {
      for (int r = 0; r < map.rows;) {
        const int band = int(draw(c.rugged_band, rng));
        const double f = draw(c.rugged_half_periods, rng);
        const double clip = draw(c.rugged_clip, rng);
        for (int k = 0; k < n; ++k) {
          const double t = f * M_PI * k / std::max(1, n - 1);
          map.at(r, end + k) = round3(kGroundHeight + std::min(triangle(t) + 1, clip));
        }
        copy_rows(map, r, r + 1, std::min(map.rows, r + band), end, n);
        r += std::max(1, band);
      }
    }
    end += n;
  }
  flat_to(end, map.cols);  // the last column
}

// One obstacle box: centre (x, y), half sizes (hx, hy), and its height above the ground.
struct Obstacle {
  double x = 0, y = 0, hx = 0, hy = 0;
  bool placed = false;
};

inline void size_obstacle_map(const ObstacleConfig& c, HeightMap& map, std::vector<char>& grid) {
  map.resize(-c.start_flat, -c.half_width, detail::cells(2 * c.half_width) + 1,
             detail::cells(c.length) + 1);
  grid.assign(map.h.size(), 0);
}

// MetaMorph's add_obstacles with place_on_grid: each box draws its half sizes, then up to
// `tries` centres uniform over the corridor less the end margins (and its own half size from
// every edge); the first centre whose footprint overlaps no earlier box is taken, and the box's
// cells in the map read its top. A box with no free centre is left out.
inline void generate_obstacles(const ObstacleConfig& c, std::mt19937_64& rng, HeightMap& map,
                               std::vector<char>& grid, std::vector<Obstacle>& out) {
  using namespace detail;
  std::fill(map.h.begin(), map.h.end(), kGroundHeight);
  std::fill(grid.begin(), grid.end(), char(0));
  const int margin = cells(c.end_margin);
  for (Obstacle& o : out) {
    o = Obstacle{};
    const double hx = draw(c.half_length, rng), hy = draw(c.half_width_box, rng);
    // Cells each side of the centre; the epsilon keeps 0.7 x 10 from rounding up to 8.
    const int sx = int(std::ceil(hx * kCellsPerMetre - 1e-9));
    const int sy = int(std::ceil(hy * kCellsPerMetre - 1e-9));
    const int r_lo = sy, r_hi = map.rows - 1 - sy, c_lo = sx + margin, c_hi = map.cols - 1 - sx - margin;
    if (r_hi <= r_lo || c_hi <= c_lo) continue;
    for (int t = 0; t < c.tries; ++t) {
      const int r = std::uniform_int_distribution<int>(r_lo, r_hi - 1)(rng);
      const int col = std::uniform_int_distribution<int>(c_lo, c_hi - 1)(rng);
      bool free = true;
      for (int rr = r - sy; rr < r + sy && free; ++rr)
        for (int cc = col - sx; cc < col + sx && free; ++cc)
          free = !grid[std::size_t(rr) * std::size_t(map.cols) + std::size_t(cc)];
      if (!free) continue;
      for (int rr = r - sy; rr < r + sy; ++rr)
        for (int cc = col - sx; cc < col + sx; ++cc) {
          grid[std::size_t(rr) * std::size_t(map.cols) + std::size_t(cc)] = 1;
          map.at(rr, cc) = round3(kGroundHeight + c.height);
        }
      o = {map.x0 + double(col) / kCellsPerMetre, map.y0 + double(r) / kCellsPerMetre,
           double(sx) / kCellsPerMetre, double(sy) / kCellsPerMetre, true};
      break;
    }
  }
}

}  // namespace odm::mujoco
