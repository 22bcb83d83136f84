// Communicator: the few collective operations data-parallel training needs, with no transport in
// sight. The header-only core trains through it unchanged on one process (SingleProcess, where
// every operation is the identity); dist/mpi_communicator.hpp (the optional odm::mpi component)
// runs it over MPI.
//
// Two promises every implementation keeps (docs/design/0064):
//   * every rank ends a collective with the same bits, so replicas that start equal stay equal;
//   * sums are formed in a fixed order for a given rank count, so a run is reproducible.
// Collectives are called by every rank in the same order; a rank that cannot go on calls
// abort(reason), which ends the whole job with the rank and the reason named rather than leaving
// the others waiting.
#pragma once

#include <cstdio>
#include <cstdlib>
#include <span>
#include <string>
#include <vector>

namespace odm::dist {

class Communicator {
 public:
  virtual ~Communicator() = default;
  virtual int rank() const = 0;
  virtual int size() const = 0;
  bool is_root() const { return rank() == 0; }

  // Element-wise sum over the ranks, in place.
  virtual void sum(std::span<double> values) = 0;
  virtual void sum(std::span<float> values) = 0;
  // Rank `root`'s values to every rank, in place.
  virtual void broadcast(std::span<double> values, int root = 0) = 0;
  virtual void broadcast(std::span<float> values, int root = 0) = 0;
  // Rank `root`'s bytes to every rank (any length; for checkpoints, not per step).
  virtual void broadcast(std::string& bytes, int root = 0) = 0;
  // Every rank's bytes, in rank order, at `root` (empty elsewhere; for checkpoints).
  virtual std::vector<std::string> gather(const std::string& mine, int root = 0) = 0;
  virtual void barrier() = 0;
  // Ends the whole job: prints "odm: rank R: reason" and stops every rank. Never returns.
  [[noreturn]] virtual void abort(const std::string& reason) = 0;
};

// One process: the collectives of a job of size 1.
class SingleProcess final : public Communicator {
 public:
  int rank() const override { return 0; }
  int size() const override { return 1; }
  void sum(std::span<double>) override {}
  void sum(std::span<float>) override {}
  void broadcast(std::span<double>, int) override {}
  void broadcast(std::span<float>, int) override {}
  void broadcast(std::string&, int) override {}
  std::vector<std::string> gather(const std::string& mine, int) override { return {mine}; }
  void barrier() override {}
  [[noreturn]] void abort(const std::string& reason) override {
    std::fprintf(stderr, "odm: %s\n", reason.c_str());
    std::exit(1);
  }
};

inline SingleProcess& single_process() {
  static SingleProcess one;
  return one;
}

}  // namespace odm::dist
