// One pool of persistent worker threads for everything odm runs in parallel: kernels splitting a
// product (kernels/threads.hpp), VectorEnv stepping its copies. One set of workers per process
// (ThreadPool::global()), so a trainer never keeps two sets spinning against each other.
//
// The caller takes part, so n threads means n - 1 workers. Each job says how many threads may
// take part; the pool grows to the largest count asked for (reserve) and workers left out of a job
// are not woken. Two ways to hand out the work (docs/design/0039):
//
//   run_strided  thread t (the caller is 0) runs tasks t, t + T, ... of the T taking part. The
//                split never depends on timing, so a kernel whose task i writes block i gets
//                bit-identical results for any thread count, and a block stays on one core.
//   run_claimed  threads claim runs of items from one atomic counter. A descheduled worker then
//                costs nothing, as the others take its items, and the caller waits only for items
//                actually claimed, never for a worker to wake and find nothing left (0013). For
//                work of uneven cost, like environment steps.
//
// In both, an exception thrown by a task is carried back: every task still runs, then the first
// exception (by thread) is rethrown to the caller. Dispatch allocates nothing (a function pointer
// and a context pointer). Threads spin briefly after a job (the next product or step usually
// follows within microseconds, and waking a sleeping thread costs more than that on this VM),
// then sleep on an atomic wait, so an idle pool costs nothing. One job runs at a time: a caller
// that finds the pool busy, or calls from inside a task, runs its whole job on its own thread, so
// the pool is safe to call from many threads.
#pragma once

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdint>
#include <exception>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <type_traits>
#include <vector>

#include "odm/core/error.hpp"

#if defined(__x86_64__) || defined(__i386__)
#include <immintrin.h>
#define ODM_CPU_RELAX() _mm_pause()
#else
#define ODM_CPU_RELAX() ((void)0)
#endif

namespace odm {

class ThreadPool {
 public:
  // `threads` counts the caller: 1 starts no worker (every job runs on the caller).
  explicit ThreadPool(int threads) {
    check_count("threads", threads);
    grow(threads);
  }
  ~ThreadPool() { stop(); }
  ThreadPool(const ThreadPool&) = delete;
  ThreadPool& operator=(const ThreadPool&) = delete;

  // The process's pool; it starts with no worker and grows as kernels and VectorEnvs ask.
  static ThreadPool& global() {
    static ThreadPool pool(1);
    return pool;
  }

  int threads() const { return size_.load(std::memory_order_acquire); }

  // Grows the pool to at least n threads (never shrinks it: a larger pool costs nothing idle).
  // Waits for a running job to finish; from inside a task it does nothing (that job holds the pool).
  void reserve(int n) {
    check_count("reserve", n);
    if (n <= threads() || in_task()) return;
    std::lock_guard<std::mutex> lock(busy_);
    grow(n);
  }

  // Calls f(i) for every i in [0, tasks) on up to `threads` threads: thread t (the caller is 0)
  // runs i = t, t + T, ... with T = min(threads, this->threads(), tasks). Returns when all ran.
  template <class F>
  void run_strided(int threads, Index tasks, F&& f) {
    run<true>(threads, tasks, f);
  }

  // Calls f(i) for every i in [0, items) on up to `threads` threads, which claim small runs of
  // items as they go. Which thread runs an item is a matter of timing.
  template <class F>
  void run_claimed(int threads, Index items, F&& f) {
    run<false>(threads, items, f);
  }

 private:
  template <bool Strided, class F>
  void run(int threads, Index tasks, F& f) {
    if (tasks <= 0) return;
    if (tasks >= (Index(1) << 31))
      throw ValueError("odm::ThreadPool: too many tasks (" + std::to_string(tasks) + ")");
    check_count("threads", threads);
    const int team = int(std::min<Index>({Index(threads), Index(this->threads()), tasks}));
    // Nested use (a kernel inside a task) runs inline; std::mutex may not be re-locked.
    if (team == 1 || in_task()) return run_inline(tasks, f);
    std::unique_lock<std::mutex> lock(busy_, std::try_to_lock);
    if (!lock.owns_lock()) return run_inline(tasks, f);
    const TaskScope scope;
    using Fn = std::remove_reference_t<F>;
    fn_ = [](void* ctx, Index i) { (*static_cast<Fn*>(ctx))(i); };
    ctx_ = const_cast<void*>(static_cast<const void*>(&f));
    if constexpr (Strided)
      strided(team, tasks);
    else
      claimed(team, tasks);
    for (int t = 0; t < team; ++t)
      if (std::exception_ptr e = errors_[std::size_t(t)]) {
        for (int u = t; u < team; ++u) errors_[std::size_t(u)] = nullptr;
        std::rethrow_exception(e);
      }
  }

  template <class F>
  static void run_inline(Index tasks, F& f) {
    std::exception_ptr first;
    for (Index i = 0; i < tasks; ++i) {
      try {
        f(i);
      } catch (...) {
        if (!first) first = std::current_exception();
      }
    }
    if (first) std::rethrow_exception(first);
  }

  // How long a thread spins for the next event before sleeping. Kernels: products follow each
  // other within microseconds, and a wake-up costs more (0031). Environments: about one copy's
  // step, yielding now and then, as the machine is shared with other processes (0013).
  struct Spin {
    std::chrono::microseconds budget;
    bool yield;
  };
  static constexpr Spin kStridedSpin{std::chrono::microseconds(300), false};
  static constexpr Spin kClaimedSpin{std::chrono::microseconds(50), true};

  template <class Ready>
  static bool spin_until(Ready ready, Spin spin) {
    const auto until = std::chrono::steady_clock::now() + spin.budget;
    for (unsigned i = 1;; ++i) {
      if (ready()) return true;
      ODM_CPU_RELAX();
      if (i % 64 == 0) {
        if (std::chrono::steady_clock::now() > until) return false;
        if (spin.yield) std::this_thread::yield();
      }
    }
  }

  // A job's go value: its generation shifted left, the low bit set for a strided job. A wake-up
  // (a futex call) is paid only for a worker that went to sleep: seq_cst on the flag and the
  // value on both sides, so either the worker sees the new value or the caller sees it asleep.
  void publish(int team, std::uint64_t go) {
    for (int t = 1; t < team; ++t) {
      Worker& w = *workers_[std::size_t(t - 1)];
      w.go.store(go, std::memory_order_seq_cst);
      if (w.sleeping.load(std::memory_order_seq_cst)) w.go.notify_one();
    }
  }

  // The caller sleeps until value == target (after its spin ran out); the side that changes the
  // value notifies only if caller_sleeping_ is set (the same handshake as publish).
  template <class T>
  void caller_sleep_until(const std::atomic<T>& value, T target) {
    caller_sleeping_.store(true, std::memory_order_seq_cst);
    for (T v; (v = value.load(std::memory_order_seq_cst)) != target;)
      value.wait(v, std::memory_order_acquire);
    caller_sleeping_.store(false, std::memory_order_relaxed);
  }

  void strided(int team, Index tasks) {
    tasks_ = tasks;
    team_ = team;
    const std::uint64_t go = (++generation_ << 1) | 1;
    // Nothing can claim while a strided job runs (a late worker of a claimed job looks there).
    state_.store((generation_ << 32) | kClosed, std::memory_order_release);
    publish(team, go);
    run_share(0, team, tasks);
    for (int t = 1; t < team; ++t) {  // each worker acknowledges: its tasks are its own
      Worker& w = *workers_[std::size_t(t - 1)];
      if (!spin_until([&] { return w.done.load(std::memory_order_acquire) == go; }, kStridedSpin))
        caller_sleep_until(w.done, go);
    }
  }

  void run_share(int t, int team, Index tasks) {
    for (Index i = t; i < tasks; i += team) {
      try {
        fn_(ctx_, i);
      } catch (...) {
        if (!errors_[std::size_t(t)]) errors_[std::size_t(t)] = std::current_exception();
      }
    }
  }

  void claimed(int team, Index items) {
    // Close the previous run first: a worker still leaving it then cannot claim anything while
    // the fields below change (its next claim sees an index past every item count).
    state_.store((generation_ << 32) | kClosed, std::memory_order_release);
    items_.store(items, std::memory_order_relaxed);
    grain_.store(std::max<Index>(1, items / (8 * Index(team))), std::memory_order_relaxed);
    done_.store(0, std::memory_order_relaxed);
    const std::uint64_t gen = ++generation_;
    state_.store(gen << 32, std::memory_order_release);
    publish(team, gen << 1);
    claim_and_run(gen, 0);
    auto finished = [&] { return done_.load(std::memory_order_acquire) == items; };
    if (!spin_until(finished, kClaimedSpin)) caller_sleep_until(done_, items);
  }

  // Claims runs of items of generation `gen` until none is left (or the generation has passed).
  void claim_and_run(std::uint64_t gen, int t) {
    const std::uint64_t tag = gen & 0xffffffffu;
    std::uint64_t s = state_.load(std::memory_order_acquire);
    for (;;) {
      if ((s >> 32) != tag) return;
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
      if (done_.fetch_add(end - begin, std::memory_order_seq_cst) + (end - begin) == items &&
          t != 0 && caller_sleeping_.load(std::memory_order_seq_cst))
        done_.notify_one();
      s = state_.load(std::memory_order_acquire);
    }
  }

  static bool& in_task() {
    thread_local bool flag = false;
    return flag;
  }
  struct TaskScope {
    TaskScope() { in_task() = true; }
    ~TaskScope() { in_task() = false; }
  };

  struct alignas(64) Worker {
    std::atomic<std::uint64_t> go{0}, done{0};
    std::atomic<bool> sleeping{false};
    std::thread thread;
  };

  void work(Worker& w, int t) {
    in_task() = true;  // a worker only ever runs tasks
    std::uint64_t seen = 0;
    Spin spin = kStridedSpin;
    for (;;) {
      std::uint64_t now = w.go.load(std::memory_order_acquire);
      if (now == seen &&
          !spin_until([&] { return (now = w.go.load(std::memory_order_acquire)) != seen; }, spin)) {
        w.sleeping.store(true, std::memory_order_seq_cst);
        while ((now = w.go.load(std::memory_order_seq_cst)) == seen)
          w.go.wait(seen, std::memory_order_acquire);
        w.sleeping.store(false, std::memory_order_relaxed);
      }
      seen = now;
      if (now == kStop) return;
      if (now & 1) {
        // The caller waits for this worker's `done`, so the job's fields stay put until then.
        spin = kStridedSpin;
        run_share(t, team_, tasks_);
        w.done.store(now, std::memory_order_seq_cst);
        if (caller_sleeping_.load(std::memory_order_seq_cst)) w.done.notify_one();
      } else {
        spin = kClaimedSpin;
        claim_and_run(now >> 1, t);
      }
    }
  }

  static void check_count(const char* what, int n) {
    if (n < 1 || n > 1024)
      throw ValueError(std::string("odm::ThreadPool: ") + what + " must be in [1, 1024], got " +
                       std::to_string(n));
  }

  void grow(int n) {
    errors_.resize(std::size_t(n));
    workers_.reserve(std::size_t(n - 1));
    for (int t = int(workers_.size()) + 1; t < n; ++t) {
      workers_.push_back(std::make_unique<Worker>());
      Worker& w = *workers_.back();
      w.thread = std::thread([this, &w, t] { work(w, t); });
    }
    size_.store(n, std::memory_order_release);
  }
  void stop() {
    for (auto& w : workers_) {
      w->go.store(kStop, std::memory_order_seq_cst);
      w->go.notify_one();
    }
    for (auto& w : workers_) w->thread.join();
    workers_.clear();
  }

  static constexpr std::uint64_t kStop = ~std::uint64_t(0);
  static constexpr std::uint64_t kClosed = 0xffffffffu;
  std::vector<std::unique_ptr<Worker>> workers_;
  std::vector<std::exception_ptr> errors_;  // one per thread, written only by that thread
  std::atomic<int> size_{1};
  std::atomic<bool> caller_sleeping_{false};
  std::mutex busy_;
  void (*fn_)(void*, Index) = nullptr;
  void* ctx_ = nullptr;
  std::uint64_t generation_ = 0;  // the count of jobs; the low 32 bits tag state_
  // Strided jobs: the number of tasks and of threads taking part.
  Index tasks_ = 0;
  int team_ = 1;
  // Claimed jobs: generation << 32 | next unclaimed item, and the run's size, grain and progress.
  std::atomic<std::uint64_t> state_{kClosed};
  std::atomic<Index> items_{0}, grain_{1}, done_{0};
};

}  // namespace odm
