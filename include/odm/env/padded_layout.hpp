// PaddedLayout: one observation and action layout that bodies of different shapes share, so one
// policy reads them all in one batch (MetaMorph's padding, docs/design/0068).
//
// K tokens (joints or limbs) of n features and m action slots each, and x exteroceptive values
// the bodies share. A body with fewer tokens fills the first ones; the rest are padding. Since
// which cells are real differs from sample to sample, the flags that say so travel in the
// observation itself, after everything else. The flat observation is
//   [0, K n)                      proprioception: token k's n features at k n (absent ones 0)
//   [K n, K n + x)                the body's exteroception
//   [K n + x, K n + x + K)        token flags: 1 where token k is a real part of the body
//   [K n + x + K, ... + K m)      action flags: 1 where slot (k, s) drives a joint
// and the flat action is all K m slots, token-major; a padded slot's value is dropped.
// The layout's Morphology (morphology()) has every cell present, no tree (all roots) and each
// slot's bounds the widest any body gives it; the per-sample truth is in the flags.
#pragma once

#include <string>

#include "odm/env/morphology.hpp"

namespace odm::env {

struct PaddedLayout {
  Index tokens = 0;    // K
  Index features = 0;  // n
  Index slots = 0;     // m
  Index extero = 0;    // x

  Index proprioception() const { return tokens * features; }  // the columns to normalise
  Index extero_begin() const { return tokens * features; }
  Index token_flags_begin() const { return extero_begin() + extero; }
  Index action_flags_begin() const { return token_flags_begin() + tokens; }
  Index flat_obs_size() const { return action_flags_begin() + tokens * slots; }
  Index flat_action_size() const { return tokens * slots; }

  void validate() const {
    if (tokens < 1 || features < 1 || slots < 1 || extero < 0)
      throw ValueError("odm::env::PaddedLayout: needs K >= 1 tokens, n >= 1 features and m >= 1 "
                       "action slots (x >= 0), got K " + std::to_string(tokens) + ", n " +
                       std::to_string(features) + ", m " + std::to_string(slots) + ", x " +
                       std::to_string(extero));
  }

  // The Morphology a vector environment of this layout reports; bounds are set by the caller.
  Morphology morphology(const std::string& name) const {
    validate();
    Morphology mo;
    mo.name = name;
    mo.joints = tokens, mo.obs_per_joint = features, mo.act_per_joint = slots;
    mo.extero = flat_obs_size() - proprioception();
    mo.obs_mask = RowMatrix<bool>::Constant(tokens, features, true);
    mo.act_mask = RowMatrix<bool>::Constant(tokens, slots, true);
    mo.parent.assign(std::size_t(tokens), -1);
    for (Index k = 0; k < tokens; ++k) mo.joint_names.push_back("token/" + std::to_string(k));
    for (Index k = 0; k < tokens; ++k)
      for (Index c = 0; c < features; ++c)
        mo.flat_obs.push_back({FlatObsEntry::Source::joint, k, c});
    for (Index e = 0; e < mo.extero; ++e) mo.flat_obs.push_back({FlatObsEntry::Source::extero, -1, e});
    for (Index k = 0; k < tokens; ++k)
      for (Index s = 0; s < slots; ++s) mo.flat_action.emplace_back(k, s);
    mo.action_low = Eigen::VectorXd::Constant(flat_action_size(), -1.0);
    mo.action_high = Eigen::VectorXd::Constant(flat_action_size(), 1.0);
    return mo;
  }

  // One body as the layout holds it: K tokens of n features and m slots and the layout's x, its
  // own cells present (the first tokens), the rest absent; flat order its cells then x. What a
  // policy over the layout reads a sample of that body as (a Unimal body of the 12 x 52 x 2
  // layout with its own exteroception comes out as its own morphology).
  Morphology body_morphology(const Morphology& body) const {
    validate();
    if (body.obs_per_joint != features || body.act_per_joint > slots)
      throw ValueError("odm::env::PaddedLayout::body_morphology: body '" + body.name + "' has n " +
                       std::to_string(body.obs_per_joint) + ", m " + std::to_string(body.act_per_joint) +
                       "; the layout n " + std::to_string(features) + ", m " + std::to_string(slots));
    Morphology mo;
    mo.name = body.name;
    mo.joints = tokens, mo.obs_per_joint = features, mo.act_per_joint = slots, mo.extero = extero;
    mo.obs_mask = RowMatrix<bool>::Constant(tokens, features, false);
    mo.act_mask = RowMatrix<bool>::Constant(tokens, slots, false);
    for (Index k = 0; k < tokens; ++k) {
      const bool own = k < body.joints;
      if (own) {
        mo.obs_mask.row(k) = body.obs_mask.row(k);
        mo.act_mask.row(k).head(body.act_per_joint) = body.act_mask.row(k);
      }
      const Index parent = own ? body.parent[std::size_t(k)] : -1;
      mo.parent.push_back(parent < tokens ? parent : -1);
      mo.joint_names.push_back(own ? body.joint_names[std::size_t(k)] : "padding/" + std::to_string(k));
    }
    for (Index k = tokens; k < body.joints; ++k)
      if (body.obs_mask.row(k).any() || body.act_mask.row(k).any())
        throw ValueError("odm::env::PaddedLayout::body_morphology: body '" + body.name + "' has cells in token " +
                         std::to_string(k) + ", beyond the layout's " + std::to_string(tokens));
    for (Index k = 0; k < tokens; ++k)
      for (Index c = 0; c < features; ++c)
        if (mo.obs_mask(k, c)) mo.flat_obs.push_back({FlatObsEntry::Source::joint, k, c});
    for (Index e = 0; e < extero; ++e) mo.flat_obs.push_back({FlatObsEntry::Source::extero, -1, e});
    mo.flat_action = body.flat_action;
    mo.action_low = body.action_low, mo.action_high = body.action_high;
    mo.validate();
    return mo;
  }

  // The layout a padded Morphology was made from (a policy given only the environment's
  // morphology recovers it); K m and K n + x + K + K m must fit.
  static PaddedLayout of(const Morphology& mo) {
    PaddedLayout l{mo.joints, mo.obs_per_joint, mo.act_per_joint,
                   mo.extero - mo.joints - mo.joints * mo.act_per_joint};
    if (l.extero < 0 || l.flat_obs_size() != mo.flat_obs_size() ||
        l.flat_action_size() != mo.flat_action_size())
      throw ValueError("odm::env::PaddedLayout::of: body '" + mo.name + "' is not in a padded "
                       "layout (its observation carries no token and action flags); run it "
                       "through env::MultiBodyEnv");
    return l;
  }
};

}  // namespace odm::env
