// Counts heap allocations of the whole process (every thread) while a window is open: every
// operator new, and (outside sanitizer builds) every malloc family call, which is where Eigen
// allocates. Include it first, in one translation unit per test executable.
#pragma once

#include <atomic>
#include <cstdlib>
#include <new>

namespace odm::test {
inline std::atomic<bool> counting_allocations{false};
inline std::atomic<long> allocations{0};
inline void count_allocation() {
  if (counting_allocations.load(std::memory_order_relaxed)) allocations.fetch_add(1);
}
// Counts the allocations made while it lives.
struct AllocationWindow {
  AllocationWindow() {
    allocations = 0;
    counting_allocations = true;
  }
  ~AllocationWindow() { counting_allocations = false; }
  long count() const { return allocations.load(); }
};
}  // namespace odm::test

// These replacements pair with each other (malloc/free), which GCC's heuristic cannot see.
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"
void* operator new(std::size_t n) {
  odm::test::count_allocation();
  if (void* p = std::malloc(n ? n : 1)) return p;
  throw std::bad_alloc();
}
void operator delete(void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }

#if !defined(__SANITIZE_ADDRESS__) && !defined(__SANITIZE_THREAD__)
extern "C" {
void* __libc_malloc(std::size_t);
void* __libc_calloc(std::size_t, std::size_t);
void* __libc_realloc(void*, std::size_t);
void* __libc_memalign(std::size_t, std::size_t);
void* malloc(std::size_t n) {
  odm::test::count_allocation();
  return __libc_malloc(n);
}
void* calloc(std::size_t n, std::size_t m) {
  odm::test::count_allocation();
  return __libc_calloc(n, m);
}
void* realloc(void* p, std::size_t n) {
  odm::test::count_allocation();
  return __libc_realloc(p, n);
}
void* aligned_alloc(std::size_t a, std::size_t n) {
  odm::test::count_allocation();
  return __libc_memalign(a, n);
}
int posix_memalign(void** out, std::size_t a, std::size_t n) noexcept {
  odm::test::count_allocation();
  *out = __libc_memalign(a, n);
  return *out ? 0 : 12;  // ENOMEM
}
}
#define ODM_TEST_COUNTS_MALLOC 1
#else
#define ODM_TEST_COUNTS_MALLOC 0
#endif
