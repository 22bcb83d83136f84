// The tests' one allocation counter: counts the heap allocations of the whole process (every
// thread) while a window is open, and the largest single request. It replaces every form of
// operator new and, outside sanitizer builds (which own malloc), the malloc family too, which is
// where Eigen and C libraries such as MuJoCo allocate. The replacements are defined once per
// executable in support/allocation_counter.cpp, which tests/CMakeLists.txt links into every test
// executable one of whose files includes this header (test files share executables: 0066).
//
// Each allocation counts once: with malloc replaced, operator new is counted by the malloc it
// calls. ODM_TEST_COUNTS_MALLOC says whether malloc is seen (a test of a C library's allocations
// skips without it).
#pragma once

#include <atomic>
#include <cstddef>
#include <cstdlib>
#include <new>

#if !defined(__SANITIZE_ADDRESS__) && !defined(__SANITIZE_THREAD__)
#define ODM_TEST_COUNTS_MALLOC 1
#else
#define ODM_TEST_COUNTS_MALLOC 0
#endif

namespace odm::test {
inline std::atomic<bool> counting_allocations{false};
inline std::atomic<long> allocations{0};
inline std::atomic<std::size_t> largest_allocation{0};
inline void count_allocation(std::size_t n) {
  if (!counting_allocations.load(std::memory_order_relaxed)) return;
  allocations.fetch_add(1, std::memory_order_relaxed);
  std::size_t l = largest_allocation.load(std::memory_order_relaxed);
  while (n > l && !largest_allocation.compare_exchange_weak(l, n, std::memory_order_relaxed)) {
  }
}
// Counts the allocations made while it lives (windows do not nest).
struct AllocationWindow {
  AllocationWindow() {
    allocations = 0;
    largest_allocation = 0;
    counting_allocations = true;
  }
  ~AllocationWindow() { counting_allocations = false; }
  AllocationWindow(const AllocationWindow&) = delete;
  AllocationWindow& operator=(const AllocationWindow&) = delete;
  long count() const { return allocations.load(); }
  std::size_t largest() const { return largest_allocation.load(); }
};
namespace detail {
inline void count_new(std::size_t n) {
  if (!ODM_TEST_COUNTS_MALLOC) count_allocation(n);
}
inline void* checked(void* p) {
  if (!p) throw std::bad_alloc();
  return p;
}
inline void* aligned(std::size_t n, std::align_val_t a) {
  const std::size_t al = static_cast<std::size_t>(a);
  return std::aligned_alloc(al, (n + al - 1) / al * al);
}
}  // namespace detail
}  // namespace odm::test
