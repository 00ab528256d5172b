#pragma once
// How long glibc's allocator keeps freed memory: the daemon's setting, shared with the benchmarks
// that measure the engine as the daemon runs it.

namespace safetymap::server {

/// glibc keeps freed memory of large blocks for reuse and raises its threshold for giving them
/// back each time one is freed; per thread arena that can keep gigabytes after a call. This fixes
/// the threshold (every block over 1 MiB goes back to the system when freed), keeps up to 2 MiB
/// free at the top of a heap (smaller calls reuse it, without an madvise and page faults each
/// time) and bounds the number of arenas, so that the rest does not multiply with the threads.
/// Process-wide; called once at start.
void bound_malloc_retention();

}  // namespace safetymap::server
