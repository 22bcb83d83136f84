// Morphology: how a body describes itself in the per-joint terms every ODM policy shares.
//
// K joints (tokens), n observation features and m action slots per joint, x exteroceptive values.
// A joint that lacks a feature or an actuator has it masked (mask true = present), so bodies of
// different shapes fill the same K x n / K x m grids. The flat layouts say where each flat entry
// (the vector a Gymnasium user of that body gets) lives in the grids.
#pragma once

#include <algorithm>
#include <cstdint>
#include <string>
#include <vector>

#include "odm/core/eigen.hpp"
#include "odm/core/error.hpp"

namespace odm::env {


// Where one flat observation entry comes from: a (joint, feature) cell, or exteroception[index].
struct FlatObsEntry {
  enum class Source : std::uint8_t { joint, extero } source;
  Index joint;    // joint row, or -1 for exteroception
  Index feature;  // column within the joint row, or index into the exteroceptive vector
};

struct Morphology {
  std::string name;                 // body name, e.g. "hopper"
  Index joints = 0;                 // K
  Index obs_per_joint = 0;          // n
  Index act_per_joint = 0;          // m
  Index extero = 0;                 // x
  RowMatrix<bool> obs_mask;         // K x n, true where the joint has that feature
  RowMatrix<bool> act_mask;         // K x m, true where the joint has that actuator
  std::vector<Index> parent;        // K entries: parent joint in the kinematic tree, -1 for a root
  std::vector<std::string> joint_names;  // K entries
  // Flat action order: flat_action[i] = (joint, slot) of the i-th entry of the flat action vector.
  std::vector<std::pair<Index, Index>> flat_action;
  // Flat observation order: one entry per element of Observation::flat.
  std::vector<FlatObsEntry> flat_obs;
  Eigen::VectorXd action_low, action_high;  // per flat action entry (n_a)

  Index flat_obs_size() const { return Index(flat_obs.size()); }        // n_s
  Index flat_action_size() const { return Index(flat_action.size()); }  // n_a

  // Throws ValueError naming the first inconsistency (mask shapes, parents, layouts, bounds).
  void validate() const {
    auto fail = [&](const std::string& what) {
      throw ValueError("odm::env::Morphology '" + name + "': " + what);
    };
    if (joints <= 0 || obs_per_joint < 0 || act_per_joint < 0 || extero < 0)
      fail("K must be positive and n, m, x non-negative");
    if (obs_mask.rows() != joints || obs_mask.cols() != obs_per_joint)
      fail("obs_mask is " + shape_string(obs_mask.rows(), obs_mask.cols()) + ", expected K x n = " +
           shape_string(joints, obs_per_joint));
    if (act_mask.rows() != joints || act_mask.cols() != act_per_joint)
      fail("act_mask is " + shape_string(act_mask.rows(), act_mask.cols()) + ", expected K x m = " +
           shape_string(joints, act_per_joint));
    if (Index(parent.size()) != joints) fail("parent must have K entries");
    if (Index(joint_names.size()) != joints) fail("joint_names must have K entries");
    for (Index k = 0; k < joints; ++k)
      if (parent[k] < -1 || parent[k] >= joints || parent[k] == k)
        fail("joint " + std::to_string(k) + " has parent " + std::to_string(parent[k]));
    // The parents must form a forest: following them from any joint reaches a root.
    for (Index k = 0; k < joints; ++k) {
      Index j = k;
      for (Index hops = 0; j != -1 && hops <= joints; ++hops) j = parent[std::size_t(j)];
      if (j != -1) fail("the parents of joint " + std::to_string(k) + " form a cycle");
    }
    RowMatrix<bool> seen = RowMatrix<bool>::Constant(joints, act_per_joint, false);
    for (const auto& [j, s] : flat_action) {
      if (j < 0 || j >= joints || s < 0 || s >= act_per_joint || !act_mask(j, s))
        fail("flat action entry (" + std::to_string(j) + ", " + std::to_string(s) +
             ") is not an unmasked action cell");
      if (seen(j, s))
        fail("flat action entry (" + std::to_string(j) + ", " + std::to_string(s) +
             ") appears twice");
      seen(j, s) = true;
    }
    if (Index(flat_action.size()) != act_mask.count())
      fail("flat action layout has " + std::to_string(flat_action.size()) +
           " entries but act_mask has " + std::to_string(act_mask.count()) + " present cells");
    for (const auto& e : flat_obs) {
      const bool ok = e.source == FlatObsEntry::Source::joint
                          ? (e.joint >= 0 && e.joint < joints && e.feature >= 0 &&
                             e.feature < obs_per_joint && obs_mask(e.joint, e.feature))
                          : (e.feature >= 0 && e.feature < extero);
      if (!ok) fail("flat observation entry points outside the present cells");
    }
    if (action_low.size() != flat_action_size() || action_high.size() != flat_action_size())
      fail("action bounds must have n_a entries");
    for (Index i = 0; i < flat_action_size(); ++i)
      if (!(action_low[i] <= action_high[i]))
        fail("action bound " + std::to_string(i) + " has low > high or NaN");
  }
};

// True when two morphologies describe the same body layout: sizes, masks, tree, names, flat
// layouts and bounds (the body name may differ). Vector environments require it of their copies.
inline bool same_morphology(const Morphology& a, const Morphology& b) {
  auto same_entry = [](const FlatObsEntry& p, const FlatObsEntry& q) {
    return p.source == q.source && p.joint == q.joint && p.feature == q.feature;
  };
  return a.joints == b.joints && a.obs_per_joint == b.obs_per_joint &&
         a.act_per_joint == b.act_per_joint && a.extero == b.extero &&
         a.obs_mask.rows() == b.obs_mask.rows() && a.obs_mask.cols() == b.obs_mask.cols() &&
         a.act_mask.rows() == b.act_mask.rows() && a.act_mask.cols() == b.act_mask.cols() &&
         a.obs_mask == b.obs_mask && a.act_mask == b.act_mask && a.parent == b.parent &&
         a.joint_names == b.joint_names && a.flat_action == b.flat_action &&
         a.flat_obs.size() == b.flat_obs.size() &&
         std::equal(a.flat_obs.begin(), a.flat_obs.end(), b.flat_obs.begin(), same_entry) &&
         a.action_low.size() == b.action_low.size() &&
         a.action_high.size() == b.action_high.size() && a.action_low == b.action_low &&
         a.action_high == b.action_high;
}

// Scatter a flat action (n_a) into the K x m grid (masked cells 0), and back.
inline void action_to_grid(const Morphology& m, const Eigen::Ref<const Eigen::VectorXd>& flat,
                           RowMatrix<double>& grid) {
  if (flat.size() != m.flat_action_size())
    throw ShapeError("odm::env::action_to_grid: action has " + std::to_string(flat.size()) +
                     " entries, body '" + m.name + "' takes " +
                     std::to_string(m.flat_action_size()));
  grid.setZero(m.joints, m.act_per_joint);
  for (Index i = 0; i < m.flat_action_size(); ++i) {
    const auto [j, s] = m.flat_action[std::size_t(i)];
    grid(j, s) = flat[i];
  }
}

inline void grid_to_action(const Morphology& m, const RowMatrix<double>& grid,
                           Eigen::VectorXd& flat) {
  if (grid.rows() != m.joints || grid.cols() != m.act_per_joint)
    throw ShapeError("odm::env::grid_to_action: grid is " + shape_string(grid.rows(), grid.cols()) +
                     ", body '" + m.name + "' has K x m = " +
                     shape_string(m.joints, m.act_per_joint));
  flat.resize(m.flat_action_size());
  for (Index i = 0; i < m.flat_action_size(); ++i) {
    const auto [j, s] = m.flat_action[std::size_t(i)];
    flat[i] = grid(j, s);
  }
}

}  // namespace odm::env
