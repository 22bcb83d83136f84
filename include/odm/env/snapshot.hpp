// Snapshots: the whole state of an environment between two steps, so a checkpointed run resumes
// bit for bit (docs/design/0038). Optional: environments that offer it satisfy Snapshottable,
// vector environments and wrappers pass it through when what they wrap does.
//
//   e.save_snapshot(io::StateWriter&) const         everything the next steps depend on
//   const Observation& e.load_snapshot(io::StateReader&)   into an environment built the same
//                                                   way; returns the current observation
//
// A snapshot is taken inside an episode (after reset() or a step that did not end it); it
// restores RNGs, counters and physics, not the environment's construction (body, settings),
// which the caller rebuilds. A stream from another body fails with a ValueError naming the field.
#pragma once

#include <concepts>

#include "odm/env/morphology.hpp"
#include "odm/env/observation.hpp"
#include "odm/io/state_stream.hpp"

namespace odm::env {

template <class E>
concept Snapshottable = requires(const E& ce, E& e, io::StateWriter& w, io::StateReader& r) {
  ce.save_snapshot(w);
  { e.load_snapshot(r) } -> std::same_as<const Observation&>;
};

// Vector environments restore every copy; their current observations are then as they were.
template <class V>
concept SnapshottableVector = requires(const V& cv, V& v, io::StateWriter& w, io::StateReader& r) {
  cv.save_snapshot(w);
  v.load_snapshot(r);
};

// An Eigen vector in and out of a stream (sizes must match on the way in).
inline void save_vector(io::StateWriter& w, std::string_view name, const Eigen::VectorXd& v) {
  w.f64s(name, std::span<const double>(v.data(), std::size_t(v.size())));
}
inline void load_vector(io::StateReader& r, std::string_view name, Eigen::VectorXd& v) {
  r.f64s(name, std::span<double>(v.data(), std::size_t(v.size())));
}

}  // namespace odm::env
