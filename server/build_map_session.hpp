#pragma once
// One BuildMap call's build, whichever transport streams it (the gRPC reactor, the JSON API's
// Server-Sent Events): tracked from its start to its end (its cancel flag in ServerState's
// running builds, cancelled at shutdown; its progress in the metrics), and its progress reports
// thinned to 1 % steps of each phase, the messages sent to the client.
#include <atomic>
#include <chrono>
#include <mutex>
#include <optional>

#include "core/safety_map/safety_map.hpp"
#include "safetymap/v1/safetymap.pb.h"
#include "server/server_state.hpp"

namespace safetymap::server {

class BuildMapSession {
 public:
  /// Tracks the build of `request` until destroyed; `cancel` is the call's flag.
  BuildMapSession(ServerState& state, const pb::BuildMapRequest& request,
                  std::atomic<bool>& cancel);
  ~BuildMapSession();
  BuildMapSession(const BuildMapSession&) = delete;
  BuildMapSession& operator=(const BuildMapSession&) = delete;

  /// The progress message for a report of the build (each phase runs from 0 to 1), or nullopt
  /// when it is less than 1 % past the last one sent of its phase and not the phase's end.
  /// Records the fraction in the metrics when it is sent. Safe from any thread.
  std::optional<pb::BuildProgress> progress(BuildPhase phase, double fraction);

 private:
  ServerState& state_;
  std::atomic<bool>& cancel_;
  const std::chrono::steady_clock::time_point start_;
  const std::int64_t tracked_;
  std::mutex mutex_;
  BuildPhase last_phase_ = BuildPhase::kSampling;
  double last_fraction_ = -1.0;
};

}  // namespace safetymap::server
