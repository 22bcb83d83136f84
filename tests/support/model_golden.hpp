// What the ODM model's golden dumps share (tests/model_golden_dump.cpp,
// tests/pretrain_loss_golden_dump.cpp): the model moved to general position and saved with the
// config the Python side rebuilds it from.
#pragma once

#include <random>
#include <string>

#include "odm/io/checkpoint.hpp"
#include "odm/model/odm_model.hpp"
#include "odm/nn/parameters.hpp"

namespace odm::test {

// Gains, biases, log-std and the near-zero last Proj_a layer moved off their initial values, so
// every gradient is tested where it is not special; then the checkpoint with the config.
inline void save_golden_model(const std::string& path, model::OdmModel<double>& model,
                              const model::ModelConfig& c, std::mt19937_64& rng) {
  std::normal_distribution<double> noise(0, 0.1);
  for (auto& p : nn::parameters<double>(model))
    for (Index i = 0; i < p.size(); ++i) p.slot->value[i] += noise(rng);
  io::save_checkpoint<double>(path, model,
                              {{"layout", std::string(model::layout_name(c.layout))},
                               {"width", std::to_string(c.width)},
                               {"encoder_layers", std::to_string(c.encoder_layers)},
                               {"encoder_ffn", std::to_string(c.encoder_ffn)},
                               {"time_layers", std::to_string(c.time_layers)},
                               {"time_ffn", std::to_string(c.time_ffn)},
                               {"timestep_buckets", std::to_string(c.timestep_buckets)},
                               {"token_hidden", c.token_hidden.empty() ? "" : std::to_string(c.token_hidden[0])},
                               {"prompt", c.prompt ? "1" : "0"},
                               {"refine_action", c.refine_action ? "1" : "0"},
                               {"refine_state", c.refine_state ? "1" : "0"}});
}

}  // namespace odm::test
