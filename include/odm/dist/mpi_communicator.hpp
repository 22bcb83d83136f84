// MpiCommunicator: dist::Communicator over MPI_COMM_WORLD (the optional component odm::mpi:
// link it and the program is an MPI program; `mpirun -np N prog` runs N ranks).
//
//   int main(int argc, char** argv) {
//     odm::dist::MpiSession mpi(argc, argv);      // MPI_Init ... MPI_Finalize
//     odm::dist::Communicator& comm = mpi.communicator();
//     return mpi.run([&] { ...train...; return 0; });  // an exception on any rank ends the job
//   }
//
// Sums are reproducible and bit-identical on every rank (communicator.hpp's promises):
//   ordered (the default): every rank's vector is gathered at rank 0, summed there in rank order
//     0, 1, ..., N-1, and the result broadcast: the same bits for a given rank count whatever
//     algorithm MPI picks. Rank 0 receives (N - 1) vectors: right for a few ranks;
//   tree: MPI_Reduce to rank 0, then MPI_Bcast of its result: MPI's own bandwidth-optimal
//     reduction. The ranks still agree bit for bit (one result, broadcast); reproducible as long as
//     MPI chooses the same algorithm for the same rank count and size, which Open MPI does.
// MPI errors are returned, not fatal (MPI_ERRORS_RETURN), and raised as odm::IoError naming the
// call. Scratch space grows to the largest vector seen and is then reused: a steady-state step
// allocates nothing.
#pragma once

#include <mpi.h>

#include <algorithm>
#include <cstdio>
#include <exception>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "odm/core/error.hpp"
#include "odm/dist/communicator.hpp"

namespace odm::dist {

enum class Reduction { ordered, tree };

namespace detail {
inline void check_mpi(int code, const char* call) {
  if (code == MPI_SUCCESS) return;
  char text[MPI_MAX_ERROR_STRING];
  int length = 0;
  MPI_Error_string(code, text, &length);
  throw IoError(std::string("odm::dist: ") + call + " failed: " + std::string(text, std::size_t(length)));
}
template <class T>
MPI_Datatype mpi_type();
template <>
inline MPI_Datatype mpi_type<double>() { return MPI_DOUBLE; }
template <>
inline MPI_Datatype mpi_type<float>() { return MPI_FLOAT; }
}  // namespace detail

class MpiCommunicator final : public Communicator {
 public:
  explicit MpiCommunicator(Reduction reduction = Reduction::ordered, MPI_Comm comm = MPI_COMM_WORLD)
      : comm_(comm), reduction_(reduction) {
    detail::check_mpi(MPI_Comm_set_errhandler(comm_, MPI_ERRORS_RETURN), "MPI_Comm_set_errhandler");
    detail::check_mpi(MPI_Comm_rank(comm_, &rank_), "MPI_Comm_rank");
    detail::check_mpi(MPI_Comm_size(comm_, &size_), "MPI_Comm_size");
  }

  int rank() const override { return rank_; }
  int size() const override { return size_; }
  Reduction reduction() const { return reduction_; }

  void sum(std::span<double> v) override { sum_impl(v, scratch_d_); }
  void sum(std::span<float> v) override { sum_impl(v, scratch_f_); }
  void broadcast(std::span<double> v, int root) override { bcast(v.data(), v.size(), root); }
  void broadcast(std::span<float> v, int root) override { bcast(v.data(), v.size(), root); }

  void broadcast(std::string& bytes, int root) override {
    unsigned long long n = bytes.size();
    detail::check_mpi(MPI_Bcast(&n, 1, MPI_UNSIGNED_LONG_LONG, root, comm_), "MPI_Bcast");
    bytes.resize(std::size_t(n));
    bcast_bytes(bytes.data(), std::size_t(n), root);
  }

  std::vector<std::string> gather(const std::string& mine, int root) override {
    unsigned long long n = mine.size();
    std::vector<unsigned long long> sizes(static_cast<std::size_t>(size_));
    detail::check_mpi(MPI_Gather(&n, 1, MPI_UNSIGNED_LONG_LONG, sizes.data(), 1,
                                 MPI_UNSIGNED_LONG_LONG, root, comm_),
                      "MPI_Gather");
    std::vector<std::string> all;
    if (rank_ == root) {
      all.resize(std::size_t(size_));
      all[std::size_t(root)] = mine;
      for (int r = 0; r < size_; ++r) {
        if (r == root) continue;
        all[std::size_t(r)].resize(std::size_t(sizes[std::size_t(r)]));
        recv_bytes(all[std::size_t(r)].data(), all[std::size_t(r)].size(), r);
      }
    } else {
      send_bytes(mine.data(), mine.size(), root);
    }
    return all;
  }

  void barrier() override { detail::check_mpi(MPI_Barrier(comm_), "MPI_Barrier"); }

  [[noreturn]] void abort(const std::string& reason) override {
    std::fprintf(stderr, "odm: rank %d of %d: %s\n", rank_, size_, reason.c_str());
    std::fflush(stderr);
    MPI_Abort(comm_, 1);
    std::_Exit(1);  // MPI_Abort does not return; this line keeps [[noreturn]] honest
  }

 private:
  template <class T>
  void sum_impl(std::span<T> v, std::vector<T>& scratch) {
    if (size_ == 1 || v.empty()) return;
    const int n = checked_count(v.size());
    if (reduction_ == Reduction::tree) {
      if (rank_ == 0)
        detail::check_mpi(MPI_Reduce(MPI_IN_PLACE, v.data(), n, detail::mpi_type<T>(), MPI_SUM, 0, comm_), "MPI_Reduce");
      else
        detail::check_mpi(MPI_Reduce(v.data(), nullptr, n, detail::mpi_type<T>(), MPI_SUM, 0, comm_), "MPI_Reduce");
    } else {
      if (rank_ == 0 && scratch.size() < v.size() * std::size_t(size_)) scratch.resize(v.size() * std::size_t(size_));
      detail::check_mpi(MPI_Gather(v.data(), n, detail::mpi_type<T>(), rank_ == 0 ? scratch.data() : nullptr,
                                   n, detail::mpi_type<T>(), 0, comm_),
                        "MPI_Gather");
      if (rank_ == 0) {  // rank 0's own vector first, then 1, 2, ...: one fixed order
        for (int r = 1; r < size_; ++r) {
          const T* other = scratch.data() + std::size_t(r) * v.size();
          for (std::size_t i = 0; i < v.size(); ++i) v[i] += other[i];
        }
      }
    }
    bcast(v.data(), v.size(), 0);
  }

  template <class T>
  void bcast(T* data, std::size_t count, int root) {
    if (size_ == 1 || count == 0) return;
    detail::check_mpi(MPI_Bcast(data, checked_count(count), detail::mpi_type<T>(), root, comm_), "MPI_Bcast");
  }
  // Bytes in pieces under INT_MAX (MPI counts are int).
  static constexpr std::size_t kPiece = std::size_t(1) << 30;
  void bcast_bytes(char* data, std::size_t n, int root) {
    for (std::size_t at = 0; at < n; at += kPiece)
      detail::check_mpi(MPI_Bcast(data + at, int(std::min(kPiece, n - at)), MPI_BYTE, root, comm_), "MPI_Bcast");
  }
  void send_bytes(const char* data, std::size_t n, int to) {
    for (std::size_t at = 0; at < n; at += kPiece)
      detail::check_mpi(MPI_Send(data + at, int(std::min(kPiece, n - at)), MPI_BYTE, to, 7, comm_), "MPI_Send");
  }
  void recv_bytes(char* data, std::size_t n, int from) {
    for (std::size_t at = 0; at < n; at += kPiece)
      detail::check_mpi(MPI_Recv(data + at, int(std::min(kPiece, n - at)), MPI_BYTE, from, 7, comm_,
                                 MPI_STATUS_IGNORE),
                        "MPI_Recv");
  }
  static int checked_count(std::size_t n) {
    if (n > std::size_t(1) << 30)
      throw ValueError("odm::dist: a collective of " + std::to_string(n) +
                       " values exceeds the 2^30 one call carries; split it");
    return int(n);
  }

  MPI_Comm comm_;
  Reduction reduction_;
  int rank_ = 0, size_ = 1;
  std::vector<double> scratch_d_;
  std::vector<float> scratch_f_;
};

// MPI_Init_thread ... MPI_Finalize around a program, and the rule that a failure on one rank
// ends the job: run(f) calls f(); an exception escaping it on any rank aborts every rank with
// that rank's message (others may be waiting in a collective and would hang otherwise).
class MpiSession {
 public:
  MpiSession(int& argc, char**& argv, Reduction reduction = Reduction::ordered) {
    int provided = 0;
    detail::check_mpi(MPI_Init_thread(&argc, &argv, MPI_THREAD_FUNNELED, &provided), "MPI_Init_thread");
    comm_.emplace(reduction);
  }
  MpiSession(const MpiSession&) = delete;
  MpiSession& operator=(const MpiSession&) = delete;
  ~MpiSession() {
    comm_.reset();
    MPI_Finalize();
  }
  MpiCommunicator& communicator() { return *comm_; }

  template <class F>
  int run(F&& f) {
    try {
      return f();
    } catch (const std::exception& e) {
      if (comm_->size() == 1) throw;  // one rank: the program's own handler reports it
      comm_->abort(e.what());
    }
  }

 private:
  std::optional<MpiCommunicator> comm_;
};

}  // namespace odm::dist
