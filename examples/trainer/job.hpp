// The job a trainer process belongs to: one process, or one rank of `mpirun -np N odm ...`
// (docs/design/0064). MPI is used only where odm was built with odm::mpi and mpirun (or another
// MPI launcher) started the process; otherwise the job is one process and nothing of MPI runs.
#pragma once

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <optional>
#include <stdexcept>
#include <string>

#include "odm/core/error.hpp"
#include "odm/dist/communicator.hpp"
#include "odm/run/run_checkpoint.hpp"
#include "odm/run/run_directory.hpp"
#if defined(ODM_WITH_MPI)
#include "odm/dist/mpi_communicator.hpp"
#endif

namespace odm::examples {

// The rank count an MPI launcher announced in the environment (Open MPI, MPICH/PMI, PMIx), or 0.
inline int launcher_ranks() {
  for (const char* name : {"OMPI_COMM_WORLD_SIZE", "PMI_SIZE", "PMIX_SIZE"})
    if (const char* v = std::getenv(name); v != nullptr && *v != '\0') return std::atoi(v);
  return 0;
}

class Job {
 public:
  Job(int& argc, char**& argv) {
    const int ranks = launcher_ranks();
#if defined(ODM_WITH_MPI)
    if (ranks > 0) mpi_.emplace(argc, argv);
#else
    (void)argc, (void)argv;
    if (ranks > 1)
      throw std::invalid_argument("started as one of " + std::to_string(ranks) +
                                  " MPI ranks, but this odm was built without MPI (install libopenmpi-dev "
                                  "and rebuild; CMake option ODM_WITH_MPI)");
#endif
  }
  dist::Communicator& comm() {
#if defined(ODM_WITH_MPI)
    if (mpi_) return mpi_->communicator();
#endif
    return dist::single_process();
  }
  bool root() { return comm().is_root(); }
  int ranks() { return comm().size(); }

 private:
#if defined(ODM_WITH_MPI)
  std::optional<dist::MpiSession> mpi_;
#endif
};

// A resumed checkpoint's rank count (odm.ranks; 1 when absent) must be this job's: a run's
// shards and per-rank states are laid out for it.
inline void refuse_other_rank_count(const run::RunMetadata& resumed, const std::string& resume, int ranks) {
  const long saved = resumed.has("odm.ranks") ? resumed.integer("odm.ranks", 1, 1 << 20) : 1;
  if (saved != ranks)
    throw std::invalid_argument("--resume: " + resume + " is a run of " + std::to_string(saved) +
                                " rank(s), this job has " + std::to_string(ranks) + "; resume it with " +
                                (saved == 1 ? std::string("one process (no mpirun)")
                                            : "mpirun -np " + std::to_string(saved)));
}

// The run folder as every rank names it; rank 0 alone locks and writes it (run::RunDirectory),
// and refuses a folder that already holds a run unless resuming or overwriting.
class RankRunFolder {
 public:
  RankRunFolder(const std::string& out, bool root, bool resuming, bool overwrite) : out_(out) {
    if (!root) return;
    dir_.emplace(out);
    for (const auto& f : dir_->removed_temporaries()) std::printf("removed a stale %s\n", f.c_str());
    if (resuming || overwrite) return;
    for (const char* f : {"checkpoint.safetensors", "progress.csv"})
      if (std::filesystem::exists(file(f)))
        throw ValueError(out + " already holds a run (" + f + "); continue it with --resume " +
                         file("checkpoint.safetensors") + ", replace it with --overwrite, or give another --out");
  }
  std::string file(const std::string& name) const { return (std::filesystem::path(out_) / name).string(); }

 private:
  std::string out_;
  std::optional<run::RunDirectory> dir_;
};

}  // namespace odm::examples
