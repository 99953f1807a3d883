#pragma once

// Counts heap allocations, for the "hot loops do not allocate" tests. Including this header
// interposes the C allocator of the test binary (glibc's malloc family): Eigen allocates with
// std::malloc and the default operator new calls malloc, so every heap allocation of the process
// passes through here. Include it in exactly one translation unit of a test binary, and keep such
// tests in binaries of their own if other tests must not be affected (they are only counted inside
// AllocationsDuring, so the overhead elsewhere is one branch per allocation).

#include <cstddef>
#include <cstdint>

extern "C" {
void* __libc_malloc(std::size_t size);
void* __libc_calloc(std::size_t count, std::size_t size);
void* __libc_realloc(void* pointer, std::size_t size);
void* __libc_memalign(std::size_t alignment, std::size_t size);
}

namespace gps::testing::internal {
inline bool g_counting = false;
inline std::int64_t g_allocations = 0;
inline void CountAllocation() {
  if (g_counting) ++g_allocations;
}
}  // namespace gps::testing::internal

extern "C" {
void* malloc(std::size_t size) {
  gps::testing::internal::CountAllocation();
  return __libc_malloc(size);
}
void* calloc(std::size_t count, std::size_t size) {
  gps::testing::internal::CountAllocation();
  return __libc_calloc(count, size);
}
void* realloc(void* pointer, std::size_t size) {
  gps::testing::internal::CountAllocation();
  return __libc_realloc(pointer, size);
}
void* memalign(std::size_t alignment, std::size_t size) {
  gps::testing::internal::CountAllocation();
  return __libc_memalign(alignment, size);
}
void* aligned_alloc(std::size_t alignment, std::size_t size) {
  gps::testing::internal::CountAllocation();
  return __libc_memalign(alignment, size);
}
int posix_memalign(void** out, std::size_t alignment, std::size_t size) {
  gps::testing::internal::CountAllocation();
  *out = __libc_memalign(alignment, size);
  return *out == nullptr ? 12 /* ENOMEM */ : 0;
}
}

namespace gps::testing {

/// Counts the heap allocations made during its lifetime (not re-entrant).
class AllocationCounter {
 public:
  AllocationCounter() {
    internal::g_allocations = 0;
    internal::g_counting = true;
  }
  ~AllocationCounter() { internal::g_counting = false; }
  AllocationCounter(const AllocationCounter&) = delete;
  AllocationCounter& operator=(const AllocationCounter&) = delete;
  std::int64_t count() const { return internal::g_allocations; }
};

/// The number of heap allocations made while `f` runs (not re-entrant).
template <typename F>
std::int64_t AllocationsDuring(F&& f) {
  internal::g_allocations = 0;
  internal::g_counting = true;
  f();
  internal::g_counting = false;
  return internal::g_allocations;
}

}  // namespace gps::testing
