// The replacement operator new / delete and (outside sanitizer builds) malloc family that
// support/allocation_counter.hpp's counter counts through. Defined once per test executable:
// replacements must not be inline, and test files share executables (tests/CMakeLists.txt).
#include "support/allocation_counter.hpp"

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
