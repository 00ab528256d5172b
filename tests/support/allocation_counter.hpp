#pragma once
// Counting heap allocations for the tests that prove a hot path allocates nothing: this header
// interposes the C allocator (glibc: malloc, calloc, realloc, aligned_alloc, posix_memalign;
// operator new goes through malloc) and counts calls while an AllocationWindow is open.
// Include it in exactly one file of a test executable (it defines the allocator functions), and
// never in a sanitizer build, whose runtime owns the allocator (tests/CMakeLists.txt skips the
// "alloc" tests there).
#include <atomic>
#include <cstddef>
#include <cstdlib>

extern "C" {
void* __libc_malloc(std::size_t size);
void* __libc_calloc(std::size_t count, std::size_t size);
void* __libc_realloc(void* pointer, std::size_t size);
void* __libc_memalign(std::size_t alignment, std::size_t size);
}

namespace safetymap::testing::allocation_counter {
inline std::atomic<bool> counting{false};
inline std::atomic<long> allocations{0};
inline void count() {
  if (counting.load(std::memory_order_relaxed)) ++allocations;
}
}  // namespace safetymap::testing::allocation_counter

extern "C" {
void* malloc(std::size_t size) noexcept {
  safetymap::testing::allocation_counter::count();
  return __libc_malloc(size);
}
void* calloc(std::size_t count, std::size_t size) noexcept {
  safetymap::testing::allocation_counter::count();
  return __libc_calloc(count, size);
}
void* realloc(void* pointer, std::size_t size) noexcept {
  safetymap::testing::allocation_counter::count();
  return __libc_realloc(pointer, size);
}
void* aligned_alloc(std::size_t alignment, std::size_t size) noexcept {
  safetymap::testing::allocation_counter::count();
  return __libc_memalign(alignment, size);
}
int posix_memalign(void** out, std::size_t alignment, std::size_t size) noexcept {
  safetymap::testing::allocation_counter::count();
  *out = __libc_memalign(alignment, size);
  return *out == nullptr ? 12 /* ENOMEM */ : 0;
}
}

namespace safetymap::testing {

/// Counts the allocations made while it lives (one window at a time).
class AllocationWindow {
 public:
  AllocationWindow() {
    allocation_counter::allocations = 0;
    allocation_counter::counting = true;
  }
  ~AllocationWindow() { close(); }
  AllocationWindow(const AllocationWindow&) = delete;
  AllocationWindow& operator=(const AllocationWindow&) = delete;
  /// Stops counting (the count stays readable).
  void close() { allocation_counter::counting = false; }
  long count() const { return allocation_counter::allocations.load(); }
};

}  // namespace safetymap::testing
