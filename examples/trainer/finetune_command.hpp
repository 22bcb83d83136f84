// `odm finetune` and `odm eval` of its checkpoints: the ODM model trained online with PPO
// (L_ft = eta_1 L_PPO + eta_2 L_pretrain), from a pretraining checkpoint or from scratch.
// docs/finetuning.md, docs/design/0066. The model's templates are heavy, so this is a
// translation unit of its own (finetune_command.cpp) and main.cpp sees only declarations.
#pragma once

#include <string>

#include "odm/dist/communicator.hpp"

namespace odm::examples {

// odm finetune --body B [--from PRETRAINED] [--preset tuned|paper] [...] (odm finetune --help);
// under mpirun -np N, data-parallel over comm's ranks (docs/design/0064).
int finetune(int argc, char** argv, dist::Communicator& comm);

// Whether a checkpoint is a finetuning run's (its odm.algo is "finetune").
bool is_finetune_checkpoint(const std::string& path);

// A finetuned checkpoint acting on its body for `episodes` episodes (deterministic unless
// stochastic): one line, or one JSON object with json.
int evaluate_finetuned(const std::string& checkpoint, const std::string& body, long episodes, long seed,
                       long copies, bool stochastic, bool json);

}  // namespace odm::examples
