// A persistent pool that runs one task per thread and waits for all of them (fork-join).
//
// Environment steps cost a few to tens of microseconds, so the pool is built once and reused:
// no thread is created per step, and a dispatch allocates nothing (a function pointer and a
// context pointer, no std::function). Workers spin briefly on a generation counter before
// sleeping on a condition variable, so back-to-back steps avoid the wake-up latency while an idle
// pool does not burn a core. The calling thread runs task 0 itself.
#pragma once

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
      stop_ = true;
      generation_.fetch_add(1, std::memory_order_release);
    }
    wake_.notify_all();
    for (std::thread& w : workers_) w.join();
  }

  int size() const { return size_; }

  // Calls task(t) for t in [0, size()) on the pool's threads and returns when all have finished.
  // If a task throws, the exception of the lowest t is rethrown here (after all have finished).
  template <class Task>
  void run(Task& task) {
    fn_ = [](void* ctx, int t) { (*static_cast<Task*>(ctx))(t); };
    ctx_ = &task;
    if (size_ > 1) {
      pending_.store(size_ - 1, std::memory_order_relaxed);
      {
        std::lock_guard lock(mutex_);
        generation_.fetch_add(1, std::memory_order_release);
      }
      wake_.notify_all();
    }
    call(0);
    if (size_ > 1) {
      if (!spin_until([&] { return pending_.load(std::memory_order_acquire) == 0; })) {
        std::unique_lock lock(done_mutex_);
        done_.wait(lock, [&] { return pending_.load(std::memory_order_acquire) == 0; });
      }
    }
    for (std::exception_ptr& e : errors_)
      if (e) {
        std::exception_ptr first = e;
        for (std::exception_ptr& f : errors_) f = nullptr;
        std::rethrow_exception(first);
      }
  }

 private:
  void call(int t) {
    try {
      fn_(ctx_, t);
    } catch (...) {
      errors_[std::size_t(t)] = std::current_exception();
    }
  }

  // Spins up to ~50 us for `ready`; false if it did not come.
  template <class Ready>
  static bool spin_until(Ready ready) {
    const auto until = std::chrono::steady_clock::now() + std::chrono::microseconds(50);
    for (unsigned i = 1;; ++i) {
      if (ready()) return true;
#if defined(__x86_64__) || defined(__i386__)
      _mm_pause();
#endif
      if (i % 64 == 0 && std::chrono::steady_clock::now() > until) return false;
    }
  }

  void work(int t) {
    std::uint64_t seen = 0;
    for (;;) {
      auto fresh = [&] { return generation_.load(std::memory_order_acquire) != seen; };
      if (!spin_until(fresh)) {
        std::unique_lock lock(mutex_);
        wake_.wait(lock, fresh);
      }
      seen = generation_.load(std::memory_order_acquire);
      if (stop_.load(std::memory_order_acquire)) return;
      call(t);
      if (pending_.fetch_sub(1, std::memory_order_acq_rel) == 1) {
        std::lock_guard lock(done_mutex_);  // pairs with the caller's wait: no lost wake-up
        done_.notify_one();
      }
    }
  }

  int size_;
  std::vector<std::thread> workers_;
  std::vector<std::exception_ptr> errors_;  // one per task, written only by that task's thread
  void (*fn_)(void*, int) = nullptr;
  void* ctx_ = nullptr;
  std::atomic<std::uint64_t> generation_{0};
  std::atomic<int> pending_{0};
  std::atomic<bool> stop_{false};
  std::mutex mutex_, done_mutex_;
  std::condition_variable wake_, done_;
};

}  // namespace odm::env
