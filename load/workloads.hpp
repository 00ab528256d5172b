#pragma once
// The calls safetymap-load makes: requests built once per kind (QueryPoint over a pool of
// configurations, UpdatePayload, GetMap, grpc.health.v1 Check), started with gRPC's callback
// API on one channel per connection.
#include <atomic>
#include <chrono>
#include <functional>
#include <memory>
#include <vector>

#include <grpcpp/grpcpp.h>

#include "grpc/health/v1/health.grpc.pb.h"
#include "load/load_options.hpp"
#include "load/speed_limit_stream.hpp"
#include "safetymap/v1/safetymap.grpc.pb.h"

namespace safetymap::load {

namespace pb = ::safetymap::v1;
namespace health = ::grpc::health::v1;
using Clock = std::chrono::steady_clock;

/// One call in flight.
struct Call {
  grpc::ClientContext context;
  google::protobuf::Arena
      arena;  // holds the reply: a few blocks instead of one allocation per sub-message
  Clock::time_point intended;  // the scheduled (open loop) or actual (closed loop) send time
  Kind kind = Kind::kQuery;
  int connection = 0;
};

/// One channel per connection, each on its own TCP connection.
std::vector<std::shared_ptr<grpc::Channel>> open_connections(const std::string& server, int count,
                                                             double connect_timeout_s);

class Workloads {
 public:
  /// Builds every request the options need; the query workload asks GetRobot for the joint
  /// limits of its random configurations. Throws std::runtime_error when that call fails.
  Workloads(const LoadOptions& options,
            const std::vector<std::shared_ptr<grpc::Channel>>& channels);

  /// Starts `call` (its kind and connection set); `done` runs on a gRPC thread at its end.
  void start(Call& call, std::function<void(grpc::Status)> done);

  std::size_t query_requests() const { return queries_.size(); }

  /// The speed-limit workload's stream on `connection` (not started), its states along the
  /// robot's trajectory starting `t_offset_s` into it.
  std::unique_ptr<SpeedLimitStream> speed_limit_stream(int connection, double t_offset_s,
                                                       const std::string& request_id,
                                                       StreamHooks hooks);

 private:
  void build_queries(const LoadOptions& options, pb::SafetyMap::Stub& stub);
  void build_speed_limit(const LoadOptions& options, pb::SafetyMap::Stub& stub);

  std::vector<std::unique_ptr<pb::SafetyMap::Stub>> stubs_;
  std::vector<std::unique_ptr<health::Health::Stub>> health_stubs_;
  std::vector<pb::QueryPointRequest> queries_;  // used in turn
  std::atomic<std::uint64_t> next_query_{0};
  pb::UpdatePayloadRequest payload_;
  pb::GetMapRequest map_;
  health::HealthCheckRequest health_;
  pb::SpeedLimitSetup speed_limit_setup_;
  std::unique_ptr<JointTrajectory> trajectory_;
  std::optional<double> rate_hz_;
};

}  // namespace safetymap::load
