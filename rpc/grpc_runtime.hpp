#pragma once
// Process-wide settings of gRPC's runtime, applied first thing in main() by safetymapd and
// safetymap-load, before gRPC creates any thread or mutex.
#include <absl/synchronization/mutex.h>

namespace safetymap::rpc {

/// Debian builds Abseil without NDEBUG, which leaves absl::Mutex deadlock detection on: every
/// lock of one of gRPC's mutexes then updates a process-wide lock graph under a global lock
/// (about a tenth of safetymapd's CPU per QueryPoint, and contention between its threads). It
/// is a debugging aid that release builds of Abseil leave off; so do we.
inline void configure_grpc_runtime() {
  absl::SetMutexDeadlockDetectionMode(absl::OnDeadlockCycle::kIgnore);
}

}  // namespace safetymap::rpc
