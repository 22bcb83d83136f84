// How many threads the kernels use, on the process's one pool (core/thread_pool.hpp).
//
// The count comes from ODM_NUM_THREADS (default 1: training loops step environments on the
// other cores, and a spinning worker on a core an environment needs costs more than it gains)
// and can be changed with set_num_threads(). Kernels split their work with a fixed strided split
// (ThreadPool::run_strided), so their results do not depend on the count (docs/design/0031).
#pragma once

#include <atomic>
#include <cstdlib>
#include <string>

#include "odm/core/error.hpp"
#include "odm/core/thread_pool.hpp"

namespace odm::kernels {

namespace detail {
inline int threads_from_environment() {
  const char* s = std::getenv("ODM_NUM_THREADS");
  if (!s || !*s) return 1;
  char* end = nullptr;
  const long n = std::strtol(s, &end, 10);
  if (*end != '\0' || n < 1 || n > 1024)
    throw ValueError(std::string("ODM_NUM_THREADS: '") + s + "' is not a thread count in [1, 1024]");
  return int(n);
}
inline std::atomic<int>& kernel_threads() {
  static std::atomic<int> n = [] {
    const int t = threads_from_environment();
    ThreadPool::global().reserve(t);
    return t;
  }();
  return n;
}
}  // namespace detail

// Threads the kernels use (ODM_NUM_THREADS, default 1).
inline int num_threads() { return detail::kernel_threads().load(std::memory_order_relaxed); }

// Sets the kernels' thread count (n in [1, 1024]) and grows the pool to it if needed.
inline void set_num_threads(int n) {
  if (n < 1 || n > 1024)
    throw ValueError("odm::kernels::set_num_threads: thread count must be in [1, 1024], got " +
                     std::to_string(n));
  detail::kernel_threads();  // read ODM_NUM_THREADS first, so it cannot override n later
  ThreadPool::global().reserve(n);
  detail::kernel_threads().store(n, std::memory_order_relaxed);
}

}  // namespace odm::kernels
