// Exteroception: the heading-rotated patch of the height map around the torso, MetaMorph's
// HfieldObs2D (envs/wrappers/hfield.py) with HFIELD.OBS_SIZE [1, 4, 4, 4] at 10 cells a metre.
//
// The patch reaches 1 m behind the torso, 4 m ahead and 4 m to each side, sampled densely near
// the torso and sparsely far off: MetaMorph's inverse-transform points, 0..n-1 scaled by
// -log(1 - i/n), cast to whole cells and deduplicated, give 30 forward offsets (-10..40 cells)
// and 47 lateral ones (-40..40): 30 x 47 = 1410 values, the paper's x for Unimal.
// Value (j, i), j over the lateral offsets from the left (+y in the torso's frame) to the right
// and i over the forward offsets from behind to ahead, stored at j x 30 + i, is the map at the
// torso's cell plus the offset turned by the torso's heading and rounded to whole cells, minus
// the map at the torso's cell: the ground relative to the ground under the torso. On flat
// ground, away from the walls, every value is 0.
#pragma once

#include <cmath>
#include <span>
#include <vector>

#include "odm_mujoco/height_map.hpp"

namespace odm::mujoco {

constexpr int kPatchForward = 30, kPatchLateral = 47;
constexpr int kPatchSize = kPatchForward * kPatchLateral;  // 1410

namespace detail {
// MetaMorph's _sample_non_uniform(end): cells 0..end with density falling off from 0.
inline std::vector<int> non_uniform(int end) {
  std::vector<int> out;
  const double last = -std::log(1 - double(end - 1) / end);
  for (int i = 0; i < end; ++i) {
    const int p = int(-std::log(1 - double(i) / end) / last * end);
    if (out.empty() || out.back() != p) out.push_back(p);
  }
  return out;
}
// _sample_non_uniform_range(low, high): the mirrored low side, then the high side, ascending.
inline std::vector<int> non_uniform_range(int low, int high) {
  std::vector<int> out;
  const std::vector<int> lo = non_uniform(low), hi = non_uniform(high);
  for (auto it = lo.rbegin(); it != lo.rend(); ++it)
    if (*it != 0) out.push_back(-*it);
  for (int v : hi) out.push_back(v);
  return out;
}
}  // namespace detail

// The patch's offsets, in cells, in the torso's frame: forward (behind < 0) and lateral (left > 0).
struct HeightPatch {
  std::vector<int> forward, lateral;  // 30 and 47 entries
  HeightPatch()
      : forward(detail::non_uniform_range(1 * kCellsPerMetre, 4 * kCellsPerMetre)),
        lateral(detail::non_uniform_range(4 * kCellsPerMetre, 4 * kCellsPerMetre)) {
    // Left first: MetaMorph's mask rows run from +y to -y.
    for (std::size_t i = 0; i < lateral.size() / 2; ++i)
      std::swap(lateral[i], lateral[lateral.size() - 1 - i]);
  }

  // Fills out (1410 values) for a torso at (x, y) heading `heading` radians (its x axis's angle
  // from the world's x axis, counter-clockwise).
  void sample(const HeightMap& map, double x, double y, double heading,
              std::span<double> out) const {
    const int r0 = map.row_of(y), c0 = map.col_of(x);
    const double ground = map.read(r0, c0);
    const double co = std::cos(heading), si = std::sin(heading);
    std::size_t k = 0;
    for (int l : lateral)
      for (int f : forward) {
        // np.around rounds half to even, as nearbyint does in the default rounding mode.
        const int dc = int(std::nearbyint(co * f - si * l));
        const int dr = int(std::nearbyint(si * f + co * l));
        out[k++] = map.read(r0 + dr, c0 + dc) - ground;
      }
  }
};

}  // namespace odm::mujoco
