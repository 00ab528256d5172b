#pragma once
// One StreamSpeedLimit stream: its setup (robot, payload, points, regions) and per-stream scratch,
// answering each controller state in turn. Shared by the gRPC stream and the HTTP JSON API's
// NDJSON form; messages of one session are answered one at a time.
#include <cstdint>
#include <memory>

#include "engine/service.hpp"
#include "engine/trajectory.hpp"
#include "safetymap/v1/safetymap.pb.h"
#include "server/handlers.hpp"

namespace safetymap::server {

class SpeedLimitSession {
 public:
  /// Whether answering `message` may block (its setup looks the robot up, perhaps in the store).
  static bool blocks(const pb::SpeedLimitRequest& message) { return message.has_setup(); }

  /// Answers the stream's next message. Errors name the message by its place in the stream
  /// ("message 3: joint_positions_rad ..."); the first message must carry a setup.
  void answer(Handlers& handlers, const pb::SpeedLimitRequest& in, pb::SpeedLimitResponse& out);

 private:
  void set_up(Handlers& handlers, const pb::SpeedLimitSetup& setup, pb::SpeedLimitResponse& out);

  engine::Service::ModelRef robot_;
  engine::TrajectoryRequest setup_;
  engine::SpeedLimitPlan plan_;
  std::unique_ptr<Workspace> ws_;
  engine::StateSpeedLimit state_;
  std::uint64_t index_ = 0;  // of the next message
};

}  // namespace safetymap::server
