// `odm pretrain` and `odm eval` of a pretraining checkpoint (the paper's "wo finetune"). The
// model's templates are heavy, so both live in their own translation unit (pretrain_command.cpp)
// and main.cpp sees only these declarations.
#pragma once

#include <string>

#include "odm/dist/communicator.hpp"

namespace odm::examples {

// odm pretrain --config FILE --out DIR [...]: the run (docs/pretraining.md). Under `mpirun -np R`
// `comm` holds the R ranks: the batch's shards are shared out, rank 0 alone prints and writes.
int pretrain(int argc, char** argv, dist::Communicator& comm);

// Whether a checkpoint is a pretraining run's (its odm.algo is "pretrain").
bool is_pretrain_checkpoint(const std::string& path);

// The pretrained model acting alone, deterministic, on each of its bodies (or only `body`):
// one line per body, or one JSON object per body with --json.
int evaluate_pretrained(const std::string& checkpoint, const std::string& body, long episodes, long seed,
                        long copies, bool json);

}  // namespace odm::examples
