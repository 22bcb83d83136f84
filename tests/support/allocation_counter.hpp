// The tests' one allocation counter: counts the heap allocations of the whole process (every
// thread) while a window is open, and the largest single request. It replaces every form of
// operator new and, outside sanitizer builds (which own malloc), the malloc family too, which is
// where Eigen and C libraries such as MuJoCo allocate. Include it first, in one translation unit
// per test executable.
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

// These replacements pair with each other (malloc/free), which GCC's heuristic cannot see.
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"
void* operator new(std::size_t n) {
  odm::test::detail::count_new(n);
  return odm::test::detail::checked(std::malloc(n ? n : 1));
}
void* operator new[](std::size_t n) { return operator new(n); }
void* operator new(std::size_t n, const std::nothrow_t&) noexcept {
  odm::test::detail::count_new(n);
  return std::malloc(n ? n : 1);
}
void* operator new[](std::size_t n, const std::nothrow_t& t) noexcept { return operator new(n, t); }
void* operator new(std::size_t n, std::align_val_t a) {
  odm::test::detail::count_new(n);
  return odm::test::detail::checked(odm::test::detail::aligned(n, a));
}
void* operator new[](std::size_t n, std::align_val_t a) { return operator new(n, a); }
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }
void operator delete(void* p, const std::nothrow_t&) noexcept { std::free(p); }
void operator delete[](void* p, const std::nothrow_t&) noexcept { std::free(p); }
void operator delete(void* p, std::align_val_t) noexcept { std::free(p); }
void operator delete[](void* p, std::align_val_t) noexcept { std::free(p); }
void operator delete(void* p, std::size_t, std::align_val_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t, std::align_val_t) noexcept { std::free(p); }

#if ODM_TEST_COUNTS_MALLOC
extern "C" {
void* __libc_malloc(std::size_t);
void* __libc_calloc(std::size_t, std::size_t);
void* __libc_realloc(void*, std::size_t);
void* __libc_memalign(std::size_t, std::size_t);
void* malloc(std::size_t n) {
  odm::test::count_allocation(n);
  return __libc_malloc(n);
}
void* calloc(std::size_t n, std::size_t m) {
  odm::test::count_allocation(n * m);
  return __libc_calloc(n, m);
}
void* realloc(void* p, std::size_t n) {
  odm::test::count_allocation(n);
  return __libc_realloc(p, n);
}
void* aligned_alloc(std::size_t a, std::size_t n) {
  odm::test::count_allocation(n);
  return __libc_memalign(a, n);
}
int posix_memalign(void** out, std::size_t a, std::size_t n) noexcept {
  odm::test::count_allocation(n);
  *out = __libc_memalign(a, n);
  return *out ? 0 : 12;  // ENOMEM
}
}
#endif
