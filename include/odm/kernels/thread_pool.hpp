// A small persistent thread pool for kernels that split one large product across cores.
//
// The caller takes part in the work, so with n threads the pool keeps n - 1 workers. Each worker
// has its own go/done flags, so a job is handed over and acknowledged without a shared queue,
// and the split is fixed (thread t runs tasks t, t + n, ...), so results never depend on timing.
// Workers
// spin briefly after a job (the next product usually follows within microseconds, and waking a
// sleeping thread costs more than that on this VM), then sleep on an atomic wait, so an idle
// pool costs nothing. One job runs at a time: a second caller that finds the pool busy runs its
// tasks itself, so kernels are safe to call from many threads.
//
// The thread count comes from ODM_NUM_THREADS (default 1: training loops usually step
// environments on the other cores) and can be changed with set_threads().
#pragma once

#include <atomic>
#include <cstdint>
#include <cstdlib>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "odm/core/error.hpp"

#if defined(__x86_64__) || defined(__i386__)
#include <immintrin.h>
#define ODM_CPU_RELAX() _mm_pause()
#else
#define ODM_CPU_RELAX() ((void)0)
#endif

namespace odm::kernels {

class ThreadPool {
 public:
  explicit ThreadPool(int threads) { start(threads); }
  ~ThreadPool() { stop(); }
  ThreadPool(const ThreadPool&) = delete;
  ThreadPool& operator=(const ThreadPool&) = delete;

  // The pool kernels use.
  static ThreadPool& global() {
    static ThreadPool pool(threads_from_environment());
    return pool;
  }

  int threads() const { return int(workers_.size()) + 1; }

  // Restarts the pool with n threads (n >= 1). Not to be called while a job runs.
  void set_threads(int n) {
    if (n < 1 || n > 1024)
      throw ValueError("odm::kernels::ThreadPool: thread count must be in [1, 1024], got " +
                       std::to_string(n));
    std::lock_guard<std::mutex> lock(busy_);
    stop();
    start(n);
  }

  // Calls f(i) for every i in [0, tasks): thread t (the caller is 0) runs i = t, t + T, ...
  // with T threads; returns when all are done. f must not throw.
  template <class F>
  void run(int tasks, F&& f) {
    if (tasks <= 0) return;
    // Nested use (a kernel inside a task) runs serially; std::mutex may not be re-locked.
    if (workers_.empty() || tasks == 1 || in_task()) {
      for (int i = 0; i < tasks; ++i) f(i);
      return;
    }
    std::unique_lock<std::mutex> lock(busy_, std::try_to_lock);
    if (!lock.owns_lock()) {
      for (int i = 0; i < tasks; ++i) f(i);
      return;
    }
    const TaskScope scope;
    using Fn = std::remove_reference_t<F>;
    // Published to each worker by the release store of its `go`, and not touched again until
    // every worker has acknowledged with `done`.
    job_ = [](void* ctx, int i) { (*static_cast<Fn*>(ctx))(i); };
    ctx_ = const_cast<void*>(static_cast<const void*>(&f));
    tasks_ = tasks;
    const std::uint64_t gen = ++generation_;
    for (auto& w : workers_) {
      w->go.store(gen, std::memory_order_release);
      w->go.notify_one();
    }
    for (int i = 0; i < tasks; i += threads()) f(i);
    for (auto& w : workers_) {  // spin a little, then sleep: the worker may have lost its core
      for (int spin = 0; spin < 20000 && w->done.load(std::memory_order_acquire) != gen; ++spin)
        ODM_CPU_RELAX();
      for (std::uint64_t d; (d = w->done.load(std::memory_order_acquire)) != gen;)
        w->done.wait(d, std::memory_order_acquire);
    }
  }

 private:
  static bool& in_task() {
    thread_local bool flag = false;
    return flag;
  }
  struct TaskScope {
    TaskScope() { in_task() = true; }
    ~TaskScope() { in_task() = false; }
  };

  struct Worker {
    std::atomic<std::uint64_t> go{0}, done{0};
    std::thread thread;
  };

  static int threads_from_environment() {
    const char* s = std::getenv("ODM_NUM_THREADS");
    if (!s || !*s) return 1;
    char* end = nullptr;
    const long n = std::strtol(s, &end, 10);
    if (*end != '\0' || n < 1 || n > 1024)
      throw ValueError(std::string("ODM_NUM_THREADS: '") + s + "' is not a thread count in [1, 1024]");
    return int(n);
  }

  void worker_loop(Worker& w, int index) {
    in_task() = true;  // a worker only ever runs tasks
    std::uint64_t seen = 0;
    while (true) {
      std::uint64_t now = w.go.load(std::memory_order_acquire);
      for (int spin = 0; spin < 20000 && now == seen; ++spin) {
        ODM_CPU_RELAX();
        now = w.go.load(std::memory_order_acquire);
      }
      while (now == seen) {
        w.go.wait(seen, std::memory_order_acquire);
        now = w.go.load(std::memory_order_acquire);
      }
      seen = now;
      if (now == kStop) return;
      for (int i = index; i < tasks_; i += threads()) job_(ctx_, i);
      w.done.store(now, std::memory_order_release);
      w.done.notify_one();
    }
  }

  void start(int n) {
    workers_.clear();
    for (int i = 1; i < n; ++i) workers_.push_back(std::make_unique<Worker>());
    for (int i = 1; i < n; ++i) {
      Worker& w = *workers_[std::size_t(i - 1)];
      w.thread = std::thread([this, &w, i] { worker_loop(w, i); });
    }
  }
  void stop() {
    for (auto& w : workers_) {
      w->go.store(kStop, std::memory_order_release);
      w->go.notify_one();
    }
    for (auto& w : workers_) w->thread.join();
    workers_.clear();
  }

  static constexpr std::uint64_t kStop = ~std::uint64_t(0);
  std::vector<std::unique_ptr<Worker>> workers_;
  std::mutex busy_;
  std::uint64_t generation_ = 0;
  void (*job_)(void*, int) = nullptr;
  void* ctx_ = nullptr;
  int tasks_ = 0;
};

// Threads the kernels use (ODM_NUM_THREADS, default 1).
inline int num_threads() { return ThreadPool::global().threads(); }
inline void set_num_threads(int n) { ThreadPool::global().set_threads(n); }

}  // namespace odm::kernels
