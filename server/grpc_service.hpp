#pragma once
// The safetymap.v1.SafetyMap callback service: one reactor per call that runs its handler
// (inline for short calls, on the worker pool for blocking ones), maps any exception to a
// status, logs one line and finishes. Cancellation and deadlines reach the handler as an
// atomic flag set from the reactor's OnCancel.
#include <mutex>
#include <vector>

#include <grpcpp/support/message_allocator.h>

#include "safetymap/v1/safetymap.grpc.pb.h"
#include "server/server_state.hpp"

namespace safetymap::server {

/// QueryPoint's request and reply on one protobuf arena per call: the reply's few dozen
/// sub-messages are carved from a block that comes with the arena and freed all at once,
/// instead of a heap allocation and a free each. A finished call's arena is reset and kept
/// for a later call (up to kSpare of them), so a call allocates nothing for its messages.
class QueryPointArenas final
    : public grpc::MessageAllocator<pb::QueryPointRequest, pb::QueryPointResponse> {
 public:
  QueryPointArenas() = default;
  QueryPointArenas(const QueryPointArenas&) = delete;
  QueryPointArenas& operator=(const QueryPointArenas&) = delete;
  ~QueryPointArenas() override;

  grpc::MessageHolder<pb::QueryPointRequest, pb::QueryPointResponse>* AllocateMessages() override;

 private:
  class Holder;
  void recycle(Holder* holder);

  static constexpr std::size_t kSpare = 64;
  std::mutex mutex_;
  std::vector<Holder*> spare_;
};

class GrpcService final : public ::safetymap::v1::SafetyMap::CallbackService {
 public:
  explicit GrpcService(ServerState& state) : state_(state) {
    SetMessageAllocatorFor_QueryPoint(&query_arenas_);
  }

  grpc::ServerUnaryReactor* RegisterRobot(grpc::CallbackServerContext* context,
                                          const pb::RegisterRobotRequest* request,
                                          pb::RegisterRobotResponse* response) override;
  grpc::ServerUnaryReactor* ListRobots(grpc::CallbackServerContext* context,
                                       const pb::ListRobotsRequest* request,
                                       pb::ListRobotsResponse* response) override;
  grpc::ServerUnaryReactor* GetRobot(grpc::CallbackServerContext* context,
                                     const pb::GetRobotRequest* request,
                                     pb::GetRobotResponse* response) override;
  grpc::ServerUnaryReactor* DeleteRobot(grpc::CallbackServerContext* context,
                                        const pb::DeleteRobotRequest* request,
                                        pb::DeleteRobotResponse* response) override;
  grpc::ServerWriteReactor<pb::BuildMapResponse>* BuildMap(
      grpc::CallbackServerContext* context, const pb::BuildMapRequest* request) override;
  grpc::ServerWriteReactor<pb::ExportSamplesResponse>* ExportSamples(
      grpc::CallbackServerContext* context, const pb::ExportSamplesRequest* request) override;
  grpc::ServerUnaryReactor* GetMap(grpc::CallbackServerContext* context,
                                   const pb::GetMapRequest* request,
                                   pb::GetMapResponse* response) override;
  grpc::ServerUnaryReactor* ListMaps(grpc::CallbackServerContext* context,
                                     const pb::ListMapsRequest* request,
                                     pb::ListMapsResponse* response) override;
  grpc::ServerUnaryReactor* UpdatePayload(grpc::CallbackServerContext* context,
                                          const pb::UpdatePayloadRequest* request,
                                          pb::UpdatePayloadResponse* response) override;
  grpc::ServerUnaryReactor* QueryPoint(grpc::CallbackServerContext* context,
                                       const pb::QueryPointRequest* request,
                                       pb::QueryPointResponse* response) override;
  grpc::ServerUnaryReactor* CheckTrajectory(grpc::CallbackServerContext* context,
                                            const pb::CheckTrajectoryRequest* request,
                                            pb::CheckTrajectoryResponse* response) override;
  grpc::ServerBidiReactor<pb::SpeedLimitRequest, pb::SpeedLimitResponse>* StreamSpeedLimit(
      grpc::CallbackServerContext* context) override;
  grpc::ServerUnaryReactor* ListBodyRegions(grpc::CallbackServerContext* context,
                                            const pb::ListBodyRegionsRequest* request,
                                            pb::ListBodyRegionsResponse* response) override;

 private:
  ServerState& state_;
  QueryPointArenas query_arenas_;
};

}  // namespace safetymap::server
