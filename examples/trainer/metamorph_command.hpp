// `odm train --algo metamorph` and `odm eval` of its checkpoints: MetaMorph's transformer
// (rl/metamorph_actor_critic.hpp) trained with PPO on one body or on many at once
// (env/multi_body_env.hpp; docs/design/0068, 0069). The templates are heavy, so they live in
// their own translation unit (metamorph_command.cpp) and main.cpp sees only these declarations.
#pragma once

#include <string>

#include "odm/dist/communicator.hpp"

namespace odm::examples {

// odm train --algo metamorph (--unimal DIR | --unimal FILE | --body NAME) [...]
int train_metamorph(int argc, char** argv, dist::Communicator& comm);

// Whether a checkpoint is a MetaMorph run's (its odm.algo is "metamorph").
bool is_metamorph_checkpoint(const std::string& path);

// Every body of the checkpoint (or only `body`), deterministic unless stochastic: one line per
// body and the mean over bodies, or one JSON object per body with --json.
int evaluate_metamorph(const std::string& checkpoint, const std::string& body, long episodes, long seed,
                       long copies, bool stochastic, bool json);

}  // namespace odm::examples
