// ModelConfig: the sizes and switches of the ODM MetaMorphFormer, and its two presets.
//
//   paper  the paper's hyperparameter table: e 128, 2 heads, attention (feed-forward) width 1024,
//          T_w 10, one-layer tokenizers and projectors ([n, e], [(K+1) e, e], [e, n_a], ...),
//          the morphology prompt, both appendix refinements, the interleaved layout
//          {Prompt, BOS, s_0, a_0, ..., a_{t-1}, s_t}.
//   code   the public code (AaronJi/OnlineDecisionMetaMorphFormer): 5 encoder layers with
//          feed-forward 1024, one GPT-2 layer with inner width 2048, window 3, 5000 timestep
//          buckets, a 512-wide hidden layer in the state/action token MLPs, no prompt, no
//          refinements, one token per step [z(a_{t-1}), z(s_t)].
// What the paper leaves open and each preset chooses is in docs/design/0044.
#pragma once

#include <string>
#include <string_view>
#include <vector>

#include "odm/core/eigen.hpp"
#include "odm/core/error.hpp"

namespace odm::model {

// How the causal transformer sees a window of T steps (docs/design/0044).
enum class Layout {
  interleaved,  // the paper: [Prompt, BOS, a_{-1}, s_0, a_0, s_1, ..., a_{T-2}, s_{T-1}]
  step_tokens,  // the public code: [Prompt, token_0, ..., token_{T-1}], token_t = W [z(a_{t-1}), z(s_t)]
};

inline std::string_view layout_name(Layout l) {
  return l == Layout::interleaved ? "interleaved" : "step_tokens";
}

// Where a window's timesteps count from (docs/design/0071). Training and acting must agree, so
// the model carries it and both read it here.
enum class TimestepOrigin {
  episode,  // the step within the episode (the paper's, as Decision Transformer)
  window,   // the step since the window's first valid step: 0 .. T_w - 1, whatever the episode's age
};

inline std::string_view timestep_origin_name(TimestepOrigin o) {
  return o == TimestepOrigin::episode ? "episode" : "window";
}

struct ModelConfig {
  std::string preset = "custom";
  Index width = 128;                  // e: joint tokens, step tokens and the time model
  Index encoder_layers = 5;           // Enc_M, pre-LN, over the K joint tokens
  Index encoder_ffn = 1024;
  Index time_layers = 3;              // the GPT-2 causal transformer
  Index time_ffn = 1024;
  Index window = 10;                  // T_w
  Index timestep_buckets = 1000;      // timestep embedding rows; later steps use the last row
  std::vector<Index> embed_hidden;    // hidden widths of Embed_o, Embed_a, Embed_x
  std::vector<Index> token_hidden;    // hidden widths of MLP_s and the action token MLP
  std::vector<Index> projector_hidden;  // hidden widths of Proj_a, Proj_s, Proj_V
  bool prompt = true;                 // the morphology prompt token
  bool refine_action = true;          // a-hat attends the current state's joint tokens
  bool refine_state = true;           // s-hat attends the previous action's joint tokens
  Layout layout = Layout::interleaved;
  TimestepOrigin timestep_origin = TimestepOrigin::episode;

  // Throws ValueError naming the first field out of range.
  void validate(Index heads) const {
    auto fail = [&](const std::string& field, Index value, const std::string& allowed) {
      throw ValueError("odm::model::ModelConfig (preset '" + preset + "'): " + field + " = " +
                       std::to_string(value) + ", allowed " + allowed);
    };
    if (width <= 0 || width % heads != 0)
      fail("width", width, "a positive multiple of the " + std::to_string(heads) + " heads");
    if (encoder_layers < 1) fail("encoder_layers", encoder_layers, ">= 1");
    if (time_layers < 1) fail("time_layers", time_layers, ">= 1");
    if (encoder_ffn < 1) fail("encoder_ffn", encoder_ffn, ">= 1");
    if (time_ffn < 1) fail("time_ffn", time_ffn, ">= 1");
    if (window < 1) fail("window", window, ">= 1");
    if (timestep_buckets < 1) fail("timestep_buckets", timestep_buckets, ">= 1");
    for (const auto* list : {&embed_hidden, &token_hidden, &projector_hidden})
      for (Index w : *list)
        if (w < 1) fail("a hidden width", w, ">= 1");
  }
};

inline ModelConfig paper_preset() {
  ModelConfig c;
  c.preset = "paper";
  c.width = 128;
  c.encoder_layers = 5;  // the paper gives no depth: the public code's encoder (0044)
  c.encoder_ffn = 1024;  // "attention dimension 1024"
  c.time_layers = 3;     // the paper gives no depth: Decision Transformer's 3 (0044)
  c.time_ffn = 1024;
  c.window = 10;
  c.timestep_buckets = 1000;  // T = 1000 steps an episode
  return c;
}

inline ModelConfig code_preset() {
  ModelConfig c;
  c.preset = "code";
  c.width = 128;
  c.encoder_layers = 5;
  c.encoder_ffn = 1024;
  c.time_layers = 1;
  c.time_ffn = 2048;
  c.window = 3;
  c.timestep_buckets = 5000;
  c.token_hidden = {512};
  c.prompt = false;
  c.refine_action = false;
  c.refine_state = false;
  c.layout = Layout::step_tokens;
  return c;
}

inline ModelConfig preset(std::string_view name) {
  if (name == "paper") return paper_preset();
  if (name == "code") return code_preset();
  throw ValueError("odm::model::preset: unknown preset '" + std::string(name) +
                   "' (known: paper, code)");
}

}  // namespace odm::model
