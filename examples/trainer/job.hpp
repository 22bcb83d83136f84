// The job a trainer process belongs to: one process, or one rank of `mpirun -np N odm ...`
// (docs/design/0064). MPI is used only where odm was built with odm::mpi and mpirun (or another
// MPI launcher) started the process; otherwise the job is one process and nothing of MPI runs.
#pragma once

#include <cstdlib>
#include <optional>
#include <stdexcept>
#include <string>

#include "odm/dist/communicator.hpp"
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

}  // namespace odm::examples
