#pragma once
// Process-wide settings of gRPC's runtime, applied first thing in main() by safetymapd and
// safetymap-load, before gRPC creates any thread or mutex; and the client channels' balancing.
#include <string_view>

#include <absl/synchronization/mutex.h>
#include <grpcpp/support/channel_arguments.h>

namespace safetymap::rpc {

/// Debian builds Abseil without NDEBUG, which leaves absl::Mutex deadlock detection on: every
/// lock of one of gRPC's mutexes then updates a process-wide lock graph under a global lock
/// (about a tenth of safetymapd's CPU per QueryPoint, and contention between its threads). It
/// is a debugging aid that release builds of Abseil leave off; so do we.
inline void configure_grpc_runtime() {
  absl::SetMutexDeadlockDetectionMode(absl::OnDeadlockCycle::kIgnore);
}

/// A target whose resolver can give several addresses (dns:///name:port, ipv4:a:p,b:p,
/// ipv6:...): the client spreads its calls over all of them (round_robin), so one name reaches
/// every replica. A plain host:port keeps gRPC's default (pick_first).
inline bool is_balanced_target(std::string_view target) {
  return target.starts_with("dns:") || target.starts_with("ipv4:") || target.starts_with("ipv6:");
}

/// Sets round_robin on `arguments` for a balanced target (is_balanced_target).
inline void set_balancing(std::string_view target, grpc::ChannelArguments& arguments) {
  if (is_balanced_target(target)) arguments.SetLoadBalancingPolicyName("round_robin");
}

}  // namespace safetymap::rpc
