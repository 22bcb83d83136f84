// The task-specific modules of one body family: tokenizers in, projectors out (the paper's
// Embed_o, Embed_a, Embed_x, MLP_s, Proj_a, Proj_s, Proj_V), sized from the family's padded layout
// (K joints, n features and m action slots per joint, x exteroceptive values).
//
// A family is the set of bodies that share one padded layout and so one set of modules: each gym
// body is its own family; every Unimal body is family "unimal" (12 limbs x 52 features, 2 slots a
// limb), so an unseen Unimal body runs with no new parameters. State_dict names are
// bodies.<family>.<module>.* (docs/design/0044).
//
// Masked (joint, feature) cells are never predicted: the projectors' outputs are multiplied by the
// body's cell masks in the graph (odm_model.hpp), so those entries are exactly 0 with no gradient.
#pragma once

#include <optional>
#include <random>
#include <string>
#include <vector>

#include "odm/env/morphology.hpp"
#include "odm/env/padded_layout.hpp"
#include "odm/nn/embedding.hpp"
#include "odm/nn/mlp.hpp"
#include "odm/nn/parameters.hpp"

namespace odm::model {

// A padded layout, named: what a family's modules are sized from.
struct BodyFamily {
  std::string name;        // "hopper", "unimal"
  Index joints = 0;        // K
  Index obs_per_joint = 0; // n
  Index act_per_joint = 0; // m
  Index extero = 0;        // x
  Index state_width() const { return joints * obs_per_joint + extero; }  // Proj_s output
  Index action_width() const { return joints * act_per_joint; }          // Proj_a output

  void validate() const {
    if (name.empty()) throw ValueError("odm::model::BodyFamily: needs a name");
    if (name.find('.') != std::string::npos)
      throw ValueError("odm::model::BodyFamily '" + name + "': a name with a dot would break "
                       "the bodies.<family>.* parameter names");
    if (joints < 1 || obs_per_joint < 1 || act_per_joint < 1 || extero < 0)
      throw ValueError("odm::model::BodyFamily '" + name + "': K = " + std::to_string(joints) +
                       ", n = " + std::to_string(obs_per_joint) + ", m = " +
                       std::to_string(act_per_joint) + ", x = " + std::to_string(extero) +
                       " (needs K, n, m >= 1 and x >= 0)");
  }
};

// The family a body's morphology lays out, under the given name (its own for a gym body,
// "unimal" for every Unimal body).
inline BodyFamily family_of(const env::Morphology& m, std::string family_name) {
  return {std::move(family_name), m.joints, m.obs_per_joint, m.act_per_joint, m.extero};
}

// The family of bodies in one padded layout (env::MultiBodyEnv): its K, n, m and x (the flags
// that follow x in the observation are no exteroception).
inline BodyFamily family_of(const env::PaddedLayout& l, std::string family_name) {
  return {std::move(family_name), l.tokens, l.features, l.slots, l.extero};
}

// Widths of an MLP: in, hidden..., out.
inline std::vector<Index> mlp_widths(Index in, const std::vector<Index>& hidden, Index out) {
  std::vector<Index> w{in};
  w.insert(w.end(), hidden.begin(), hidden.end());
  w.push_back(out);
  return w;
}

template <class S>
struct BodyModules {
  BodyModules(const BodyFamily& f, Index e, const std::vector<Index>& embed_hidden,
              const std::vector<Index>& token_hidden, const std::vector<Index>& projector_hidden)
      : family(f),
        embed_o(mlp_widths(f.obs_per_joint, embed_hidden, e)),
        embed_a(mlp_widths(f.act_per_joint, embed_hidden, e)),
        joint_position(f.joints, e),
        state_token(mlp_widths(f.joints * e + (f.extero > 0 ? e : 0), token_hidden, e)),
        action_token(mlp_widths(f.joints * e, token_hidden, e)),
        proj_a(mlp_widths(e, projector_hidden, f.action_width())),
        proj_s(mlp_widths(e, projector_hidden, f.state_width())),
        proj_v(mlp_widths(e, projector_hidden, 1)),
        log_std(1, f.action_width()),
        projector_layers_(Index(projector_hidden.size()) + 1) {
    if (f.extero > 0) embed_x.emplace(mlp_widths(f.extero, embed_hidden, e));
  }

  // Linear layers and LayerNorms as PyTorch makes them; embeddings N(0, 0.02) (GPT-2's);
  // the last layer of Proj_a U(+-0.01) with bias 0 (the public code's), so the first actions are
  // near 0; log-std 0.
  void reset(std::mt19937_64& rng) {
    embed_o.reset(rng), embed_a.reset(rng);
    if (embed_x) embed_x->reset(rng);
    nn::init::normal(joint_position.weight, 0.0, 0.02, rng);
    state_token.reset(rng), action_token.reset(rng);
    proj_a.reset(rng), proj_s.reset(rng), proj_v.reset(rng);
    const std::string last = "linears." + std::to_string(projector_layers_ - 1);
    nn::initialize(proj_a, rng, {{last + ".weight", nn::Init::uniform(0.01)},
                                 {last + ".bias", nn::Init::constant(0.0)}});
    nn::init::constant(log_std, 0.0);
  }

  template <class F>
  void visit(F&& f) {
    f("embed_o", embed_o), f("embed_a", embed_a);
    if (embed_x) f("embed_x", *embed_x);
    f("joint_position", joint_position);
    f("state_token", state_token), f("action_token", action_token);
    f("proj_a", proj_a), f("proj_s", proj_s), f("proj_v", proj_v);
    f("log_std", log_std);
  }

  BodyFamily family;
  nn::Mlp<S> embed_o;                  // n -> e, per joint
  nn::Mlp<S> embed_a;                  // m -> e, per joint
  std::optional<nn::Mlp<S>> embed_x;   // x -> e; absent when x = 0
  nn::Embedding<S> joint_position;     // K x e, added to both joint-token kinds
  nn::Mlp<S> state_token;              // MLP_s: [K encoded joints, x^e] -> s^p
  nn::Mlp<S> action_token;             // K encoded action joints -> a^p
  nn::Mlp<S> proj_a;                   // e -> K m action grid (the Gaussian mean)
  nn::Mlp<S> proj_s;                   // e -> K n + x state (grid, then exteroception)
  nn::Mlp<S> proj_v;                   // e -> 1 state value
  ad::Param<S> log_std;                // 1 x K m, state-independent (PPO)

 private:
  Index projector_layers_;
};

}  // namespace odm::model
