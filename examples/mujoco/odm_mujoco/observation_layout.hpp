// A Gymnasium-style flat observation as a list of segments of mjData (qpos[1:], clipped qvel,
// cinert, ...), and the Morphology that maps it onto per-joint tokens.
//
// Every qpos/qvel entry of a tokenized joint becomes a cell of that joint's token; each distinct
// per-joint quantity (angle, cos, sin, velocity) gets m columns (one per joint slot), in the order
// the segments first use it, so hopper gets (angle, velocity) and reacher (cos, sin, velocity).
// Everything else is exteroception, in flat order. The flat vector is computed straight from
// mjData in the body's Gymnasium order and scattered into the grid, so both forms always agree.
#pragma once

#include <mujoco/mujoco.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include "odm/env/morphology.hpp"
#include "odm_mujoco/joint_tokens.hpp"

namespace odm::mujoco {

enum class Quantity {
  qpos,           // qpos[begin, end)
  cos_qpos,       // cos(qpos[begin, end))
  sin_qpos,       // sin(qpos[begin, end))
  qvel,           // qvel[begin, end)
  cinert,         // cinert of bodies [begin, end), 10 each
  cvel,           // cvel of bodies [begin, end), 6 each
  qfrc_actuator,  // qfrc_actuator[begin, end)
  cfrc_ext,       // cfrc_ext of bodies [begin, end), 6 each
  body_offset,    // xpos[body a] - xpos[body b] (3 values); begin = a, end = b
};

struct Segment {
  Quantity quantity;
  int begin = 0, end = 0;
  double clip = std::numeric_limits<double>::infinity();  // values clipped to [-clip, clip]
};

class ObservationLayout {
 public:
  ObservationLayout() = default;
  ObservationLayout(const mjModel* m, std::vector<Segment> segments)
      : segments_(std::move(segments)) {
    for (const Segment& s : segments_) {
      const int limit = limit_of(m, s.quantity);
      const bool ok = s.quantity == Quantity::body_offset
                          ? (s.begin >= 0 && s.begin < m->nbody && s.end >= 0 && s.end < m->nbody)
                          : (s.begin >= 0 && s.begin <= s.end && s.end <= limit);
      if (!ok)
        throw ValueError("odm::mujoco::ObservationLayout: segment [" + std::to_string(s.begin) +
                         ", " + std::to_string(s.end) + ") is outside model '" +
                         std::string(m->names) + "'");
    }
  }

  Index size() const {
    Index n = 0;
    for (const Segment& s : segments_) n += width(s);
    return n;
  }

  // Writes the flat observation (size()) from mjData.
  void compute(const mjData* d, Eigen::VectorXd& flat) const {
    Index i = 0;
    for (const Segment& s : segments_) {
      const double c = s.clip;
      auto put = [&](double v) { flat[i++] = std::clamp(v, -c, c); };
      switch (s.quantity) {
        case Quantity::qpos:
          for (int k = s.begin; k < s.end; ++k) put(d->qpos[k]);
          break;
        case Quantity::cos_qpos:
          for (int k = s.begin; k < s.end; ++k) put(std::cos(d->qpos[k]));
          break;
        case Quantity::sin_qpos:
          for (int k = s.begin; k < s.end; ++k) put(std::sin(d->qpos[k]));
          break;
        case Quantity::qvel:
          for (int k = s.begin; k < s.end; ++k) put(d->qvel[k]);
          break;
        case Quantity::cinert:
          for (int k = 10 * s.begin; k < 10 * s.end; ++k) put(d->cinert[k]);
          break;
        case Quantity::cvel:
          for (int k = 6 * s.begin; k < 6 * s.end; ++k) put(d->cvel[k]);
          break;
        case Quantity::qfrc_actuator:
          for (int k = s.begin; k < s.end; ++k) put(d->qfrc_actuator[k]);
          break;
        case Quantity::cfrc_ext:
          for (int k = 6 * s.begin; k < 6 * s.end; ++k) put(d->cfrc_ext[k]);
          break;
        case Quantity::body_offset:
          for (int k = 0; k < 3; ++k) put(d->xpos[3 * s.begin + k] - d->xpos[3 * s.end + k]);
          break;
      }
    }
  }

  // The morphology for body `name`: tokens from the kinematic tree, flat layouts from segments.
  env::Morphology morphology(const mjModel* m, const std::string& name) const {
    const JointTokens tokens = actuated_joint_tokens(m);
    if (tokens.tokens.empty())
      throw ValueError("odm::mujoco: body '" + name + "' has no actuated hinge or slide joint");
    const int slots = tokens.max_joints;
    // Which per-joint quantity (column block) each flat entry is, and which joint it belongs to.
    std::vector<Quantity> kinds;
    auto kind_column = [&](Quantity q) {
      const auto it = std::find(kinds.begin(), kinds.end(), q);
      if (it != kinds.end()) return Index(it - kinds.begin());
      kinds.push_back(q);
      return Index(kinds.size() - 1);
    };
    struct Cell {
      int joint;
      Index column_block;
    };
    std::vector<Cell> cells;  // per flat entry; joint -1 = exteroception
    for (const Segment& s : segments_) {
      for (Index k = 0; k < width(s); ++k) {
        int joint = -1;
        const int index = s.begin + int(k);
        if (s.quantity == Quantity::qpos || s.quantity == Quantity::cos_qpos ||
            s.quantity == Quantity::sin_qpos)
          joint = scalar_joint_at_qpos(m, index);
        else if (s.quantity == Quantity::qvel)
          joint = scalar_joint_at_dof(m, index);
        if (joint >= 0 && tokens.token_of_joint[std::size_t(joint)] < 0) joint = -1;
        // A joint's angle and velocity share the "angle" and "velocity" columns whatever their
        // transform; cos/sin get their own.
        cells.push_back({joint, joint >= 0 ? kind_column(s.quantity) : -1});
      }
    }
    env::Morphology mo;
    mo.name = name;
    mo.joints = Index(tokens.tokens.size());
    mo.act_per_joint = slots;
    mo.obs_per_joint = Index(kinds.size()) * slots;
    mo.obs_mask.setConstant(mo.joints, mo.obs_per_joint, false);
    mo.act_mask.setConstant(mo.joints, mo.act_per_joint, false);
    for (const JointToken& t : tokens.tokens) {
      mo.parent.push_back(t.parent);
      mo.joint_names.push_back(t.name);
    }
    Index extero = 0;
    for (const Cell& c : cells) {
      if (c.joint < 0) {
        mo.flat_obs.push_back({env::FlatObsEntry::Source::extero, -1, extero++});
        continue;
      }
      const Index row = tokens.token_of_joint[std::size_t(c.joint)];
      const Index col = c.column_block * slots + tokens.slot_of_joint[std::size_t(c.joint)];
      if (mo.obs_mask(row, col))
        throw ValueError("odm::mujoco: body '" + name + "': joint '" + joint_name(m, c.joint) +
                         "' appears twice in the observation");
      mo.obs_mask(row, col) = true;
      mo.flat_obs.push_back({env::FlatObsEntry::Source::joint, row, col});
    }
    mo.extero = extero;
    const std::vector<int> joint_of = actuated_joint_of_actuator(m);
    mo.action_low.resize(m->nu);
    mo.action_high.resize(m->nu);
    for (int a = 0; a < m->nu; ++a) {
      const int j = joint_of[std::size_t(a)];
      mo.flat_action.emplace_back(tokens.token_of_joint[std::size_t(j)],
                                  tokens.slot_of_joint[std::size_t(j)]);
      mo.act_mask(tokens.token_of_joint[std::size_t(j)], tokens.slot_of_joint[std::size_t(j)]) =
          true;
      const bool limited = m->actuator_ctrllimited[a];
      const double inf = std::numeric_limits<double>::infinity();
      mo.action_low[a] = limited ? m->actuator_ctrlrange[2 * a] : -inf;
      mo.action_high[a] = limited ? m->actuator_ctrlrange[2 * a + 1] : inf;
    }
    mo.validate();
    return mo;
  }

  const std::vector<Segment>& segments() const { return segments_; }

 private:
  static int limit_of(const mjModel* m, Quantity q) {
    switch (q) {
      case Quantity::qpos:
      case Quantity::cos_qpos:
      case Quantity::sin_qpos:
        return m->nq;
      case Quantity::qvel:
      case Quantity::qfrc_actuator:
        return m->nv;
      default:
        return m->nbody;
    }
  }
  static Index width(const Segment& s) {
    switch (s.quantity) {
      case Quantity::cinert:
        return 10 * Index(s.end - s.begin);
      case Quantity::cvel:
      case Quantity::cfrc_ext:
        return 6 * Index(s.end - s.begin);
      case Quantity::body_offset:
        return 3;
      default:
        return s.end - s.begin;
    }
  }
  // The hinge/slide joint whose single qpos entry is at `index`, or -1.
  static int scalar_joint_at_qpos(const mjModel* m, int index) {
    for (int j = 0; j < m->njnt; ++j)
      if ((m->jnt_type[j] == mjJNT_HINGE || m->jnt_type[j] == mjJNT_SLIDE) &&
          m->jnt_qposadr[j] == index)
        return j;
    return -1;
  }
  static int scalar_joint_at_dof(const mjModel* m, int dof) {
    const int j = m->dof_jntid[dof];
    return (m->jnt_type[j] == mjJNT_HINGE || m->jnt_type[j] == mjJNT_SLIDE) ? j : -1;
  }

  std::vector<Segment> segments_;
};

}  // namespace odm::mujoco
