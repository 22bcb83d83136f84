// A persistent pool that runs `items` independent work items and waits for them (fork-join).
//
// Environment steps cost a few to tens of microseconds, so the pool is built once and reused: no
// thread is created per step, and a dispatch allocates nothing (a function pointer and a context
// pointer, no std::function). Threads, the caller included, claim small runs of items from one
// atomic counter instead of owning fixed chunks: on a machine shared with other processes a
// descheduled worker then costs nothing, as the others take its items, and the caller waits only
// for items actually claimed, never for a thread to wake up and find nothing left. Which thread
// runs an item never changes its result. Idle workers spin briefly (yielding) before sleeping on a
// condition variable, so back-to-back steps avoid the wake-up latency without burning a core.
#pragma once

#include <algorithm>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <exception>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#if defined(__x86_64__) || defined(__i386__)
#include <immintrin.h>
#endif

#include "odm/core/error.hpp"

namespace odm::env {

class ThreadPool {
 public:
  // `threads` counts the caller: 1 runs everything inline and starts no thread.
  explicit ThreadPool(int threads) : size_(threads) {
    if (threads < 1)
      throw ValueError("odm::env::ThreadPool: threads must be at least 1, got " +
                       std::to_string(threads));
    errors_.resize(std::size_t(threads));
    workers_.reserve(std::size_t(threads - 1));
    for (int t = 1; t < threads; ++t) workers_.emplace_back([this, t] { work(t); });
  }
  ThreadPool(const ThreadPool&) = delete;
  ThreadPool& operator=(const ThreadPool&) = delete;
  ~ThreadPool() {
    {
      std::lock_guard lock(mutex_);
      stop_.store(true, std::memory_order_relaxed);
      state_.store((generation_ + 1) << 32, std::memory_order_release);
    }
    wake_.notify_all();
    for (std::thread& w : workers_) w.join();
  }

  int size() const { return size_; }

  // Calls task(i) for every i in [0, items) on the pool's threads; returns when all have run.
  // If a task throws, one of the exceptions is rethrown here after all items have run (callers
  // that need a particular one, like VectorEnv, catch inside the task).
  template <class Task>
  void run(Index items, Task& task) {
    if (items <= 0) return;
    if (items >= (Index(1) << 30))
      throw ValueError("odm::env::ThreadPool::run: too many items (" + std::to_string(items) + ")");
    // Close the previous run first: a worker still leaving it then cannot claim anything while
    // the fields below change (its next claim sees an index past every item count).
    state_.store((generation_ << 32) | kClosed, std::memory_order_release);
    fn_ = [](void* ctx, Index i) { (*static_cast<Task*>(ctx))(i); };
    ctx_ = &task;
    items_.store(items, std::memory_order_relaxed);
    grain_.store(std::max<Index>(1, items / (8 * Index(size_))), std::memory_order_relaxed);
    done_.store(0, std::memory_order_relaxed);
    if (size_ > 1) {
      {
        std::lock_guard lock(mutex_);
        ++generation_;
        state_.store(generation_ << 32, std::memory_order_release);
      }
      wake_.notify_all();
    } else {
      ++generation_;
      state_.store(generation_ << 32, std::memory_order_relaxed);
    }
    claim_and_run(generation_, 0);
    if (size_ > 1 && !spin_until([&] { return finished(items); })) {
      std::unique_lock lock(done_mutex_);
      all_done_.wait(lock, [&] { return finished(items); });
    }
    for (std::exception_ptr& e : errors_)
      if (e) {
        std::exception_ptr first = e;
        for (std::exception_ptr& f : errors_) f = nullptr;
        std::rethrow_exception(first);
      }
  }

 private:
  bool finished(Index items) const { return done_.load(std::memory_order_acquire) == items; }

  // Claims runs of items of generation `gen` until none is left (or the generation has passed).
  void claim_and_run(std::uint64_t gen, int t) {
    std::uint64_t s = state_.load(std::memory_order_acquire);
    for (;;) {
      if ((s >> 32) != gen) return;
      const Index begin = Index(s & 0xffffffffu);
      const Index items = items_.load(std::memory_order_relaxed);
      if (begin >= items) return;
      const Index grain = grain_.load(std::memory_order_relaxed);
      if (!state_.compare_exchange_weak(s, s + std::uint64_t(grain), std::memory_order_acq_rel,
                                        std::memory_order_acquire))
        continue;
      // The claim succeeded, so this run is still open: items, grain and task are its own.
      const Index end = std::min(items, begin + grain);
      for (Index i = begin; i < end; ++i) {
        try {
          fn_(ctx_, i);
        } catch (...) {
          if (!errors_[std::size_t(t)]) errors_[std::size_t(t)] = std::current_exception();
        }
      }
      if (done_.fetch_add(end - begin, std::memory_order_acq_rel) + (end - begin) == items &&
          t != 0) {
        std::lock_guard lock(done_mutex_);  // pairs with the caller's wait: no lost wake-up
        all_done_.notify_one();
      }
      s = state_.load(std::memory_order_acquire);
    }
  }

  // Spins (pausing, yielding the core now and then) up to ~50 us for `ready`: long enough to
  // cover a step's imbalance between threads (about one copy) so workers rarely need a wake-up.
  template <class Ready>
  static bool spin_until(Ready ready) {
    const auto until = std::chrono::steady_clock::now() + std::chrono::microseconds(50);
    for (unsigned i = 1;; ++i) {
      if (ready()) return true;
#if defined(__x86_64__) || defined(__i386__)
      _mm_pause();
#endif
      if (i % 64 == 0) {
        if (std::chrono::steady_clock::now() > until) return false;
        std::this_thread::yield();
      }
    }
  }

  void work(int t) {
    std::uint64_t seen = 0;
    for (;;) {
      auto fresh = [&] { return (state_.load(std::memory_order_acquire) >> 32) != seen; };
      if (!spin_until(fresh)) {
        std::unique_lock lock(mutex_);
        wake_.wait(lock, fresh);
      }
      if (stop_.load(std::memory_order_acquire)) return;
      seen = state_.load(std::memory_order_acquire) >> 32;
      claim_and_run(seen, t);
    }
  }

  int size_;
  std::vector<std::thread> workers_;
  std::vector<std::exception_ptr> errors_;  // one per thread, written only by that thread
  void (*fn_)(void*, Index) = nullptr;
  void* ctx_ = nullptr;
  static constexpr std::uint64_t kClosed = 0xffffffffu;
  std::uint64_t generation_ = 0;             // the caller's count of runs
  std::atomic<std::uint64_t> state_{0};      // generation << 32 | next unclaimed item
  std::atomic<Index> items_{0}, grain_{1}, done_{0};
  std::atomic<bool> stop_{false};
  std::mutex mutex_, done_mutex_;
  std::condition_variable wake_, all_done_;
};

}  // namespace odm::env
