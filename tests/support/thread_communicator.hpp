// ThreadCommunicator: R "ranks" as R threads of one test process, so a library trainer's
// data-parallel path (dist::Communicator) is checked without MPI, in every build. The collectives
// keep dist::Communicator's promises the way MpiCommunicator's ordered reduction does: rank 0 sums
// the ranks' vectors in rank order 0..R-1 and every rank copies the one result.
//
//   ThreadRanks ranks(2);
//   ranks.run([&](dist::Communicator& comm) { ... one rank's work ... });
#pragma once

#include <barrier>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <functional>
#include <span>
#include <string>
#include <thread>
#include <vector>

#include "odm/dist/communicator.hpp"

namespace odm::test {

class ThreadRanks {
 public:
  explicit ThreadRanks(int n) : n_(n), barrier_(n), slots_(std::size_t(n)), texts_(std::size_t(n)) {}
  int size() const { return n_; }

  // Runs work on every rank's thread and waits for all; an exception is rethrown (the first, by
  // rank) after every thread ended. Only for errors every rank meets before any collective (a
  // refused configuration): a rank throwing mid-run would leave the others in a barrier.
  void run(const std::function<void(dist::Communicator&)>& work);

  // The shared half of a collective, for ThreadCommunicator.
  template <class T>
  void sum(int rank, std::span<T> v) {
    slots_[std::size_t(rank)] = v.data();
    barrier_.arrive_and_wait();
    if (rank == 0) {
      result_.assign(v.size() * sizeof(T), 0);
      T* out = reinterpret_cast<T*>(result_.data());
      for (std::size_t i = 0; i < v.size(); ++i) {
        T s = static_cast<const T*>(slots_[0])[i];
        for (int r = 1; r < n_; ++r) s += static_cast<const T*>(slots_[std::size_t(r)])[i];
        out[i] = s;
      }
    }
    barrier_.arrive_and_wait();
    const T* out = reinterpret_cast<const T*>(result_.data());
    std::copy(out, out + v.size(), v.begin());
    barrier_.arrive_and_wait();
  }
  template <class T>
  void broadcast(int rank, std::span<T> v, int root) {
    slots_[std::size_t(rank)] = v.data();
    barrier_.arrive_and_wait();
    if (rank != root) {
      const T* from = static_cast<const T*>(slots_[std::size_t(root)]);
      std::copy(from, from + v.size(), v.begin());
    }
    barrier_.arrive_and_wait();
  }
  void broadcast(int rank, std::string& bytes, int root) {
    texts_[std::size_t(rank)] = bytes;
    barrier_.arrive_and_wait();
    if (rank != root) bytes = texts_[std::size_t(root)];
    barrier_.arrive_and_wait();
  }
  std::vector<std::string> gather(int rank, const std::string& mine, int root) {
    texts_[std::size_t(rank)] = mine;
    barrier_.arrive_and_wait();
    std::vector<std::string> all;
    if (rank == root) all = texts_;
    barrier_.arrive_and_wait();
    return all;
  }
  void barrier() { barrier_.arrive_and_wait(); }

 private:
  int n_;
  std::barrier<> barrier_;
  std::vector<const void*> slots_;
  std::vector<std::string> texts_;
  std::vector<unsigned char> result_;
};

class ThreadCommunicator final : public dist::Communicator {
 public:
  ThreadCommunicator(ThreadRanks& ranks, int rank) : ranks_(ranks), rank_(rank) {}
  int rank() const override { return rank_; }
  int size() const override { return ranks_.size(); }
  void sum(std::span<double> v) override { ranks_.sum(rank_, v); }
  void sum(std::span<float> v) override { ranks_.sum(rank_, v); }
  void broadcast(std::span<double> v, int root) override { ranks_.broadcast(rank_, v, root); }
  void broadcast(std::span<float> v, int root) override { ranks_.broadcast(rank_, v, root); }
  void broadcast(std::string& bytes, int root) override { ranks_.broadcast(rank_, bytes, root); }
  std::vector<std::string> gather(const std::string& mine, int root) override { return ranks_.gather(rank_, mine, root); }
  void barrier() override { ranks_.barrier(); }
  // A test rank that cannot go on would leave the others in a barrier: end the test process.
  [[noreturn]] void abort(const std::string& reason) override {
    std::fprintf(stderr, "thread rank %d of %d: %s\n", rank_, ranks_.size(), reason.c_str());
    std::abort();
  }

 private:
  ThreadRanks& ranks_;
  int rank_;
};

inline void ThreadRanks::run(const std::function<void(dist::Communicator&)>& work) {
  std::vector<std::exception_ptr> errors(static_cast<std::size_t>(n_));
  std::vector<std::thread> threads;
  for (int r = 0; r < n_; ++r)
    threads.emplace_back([&, r] {
      ThreadCommunicator comm(*this, r);
      try {
        work(comm);
      } catch (...) {
        errors[std::size_t(r)] = std::current_exception();
      }
    });
  for (auto& t : threads) t.join();
  for (auto& e : errors)
    if (e) std::rethrow_exception(e);
}

}  // namespace odm::test
