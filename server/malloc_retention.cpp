#include "server/malloc_retention.hpp"

#include <malloc.h>

#include <algorithm>
#include <thread>

namespace safetymap::server {

void bound_malloc_retention() {
  constexpr int kMmapThreshold = 1 << 20;
  mallopt(M_MMAP_THRESHOLD, kMmapThreshold);
  mallopt(M_TRIM_THRESHOLD, 2 * kMmapThreshold);
  mallopt(M_ARENA_MAX, static_cast<int>(2 * std::max(1u, std::thread::hardware_concurrency())));
}

}  // namespace safetymap::server
