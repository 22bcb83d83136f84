// `odm train --algo dt` and `odm eval --algo dt`: the Decision Transformer trained offline on one
// dataset and played online conditioned on a target return. The model's templates live in their
// own translation unit (dt_command.cpp); main.cpp and eval_command.hpp see only these
// declarations. docs/baselines.md, docs/design/0070.
#pragma once

#include <string>

#include "odm/dist/communicator.hpp"

namespace odm::examples {

// The value of --algo among a command's arguments ("" when not given): lets `odm train` hand a
// DT run to train_dt before its PPO settings table reads the flags.
std::string algo_flag(int argc, char** argv);

// odm train --algo dt --dataset FILE [--out DIR] [...] (odm train --algo dt --help).
// Under mpirun -np N: data-parallel over comm's ranks, N shards unless --shards (docs/design/0064).
int train_dt(int argc, char** argv, dist::Communicator& comm);

// Plays a DT checkpoint for `episodes` episodes conditioned on target_return (NaN: the value the
// checkpoint stores, which is the dataset's best episode return). Prints one line, or one JSON
// object with --json.
int evaluate_dt(const std::string& checkpoint, const std::string& body, double target_return, long episodes,
                long seed, long copies, bool json);

}  // namespace odm::examples
