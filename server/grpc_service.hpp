#pragma once
// The safetymap.v1.SafetyMap callback service: one reactor per call that runs its handler
// (inline for short calls, on the worker pool for blocking ones), maps any exception to a
// status, logs one line and finishes. Cancellation and deadlines reach the handler as an
// atomic flag set from the reactor's OnCancel.
#include <atomic>
#include <mutex>
#include <set>

#include "safetymap/v1/safetymap.grpc.pb.h"
#include "server/auth.hpp"
#include "server/handlers.hpp"
#include "server/metrics.hpp"
#include "server/worker_pool.hpp"

namespace safetymap::server {

/// What every reactor shares: the handlers (null until the store is open), the tokens (set
/// before the server starts), the pool, the metrics and the cancel flags of running map builds
/// (cancelled on shutdown).
class ServerState {
 public:
  explicit ServerState(std::size_t threads, std::size_t max_queue) : pool(threads, max_queue) {}

  std::atomic<Handlers*> handlers{nullptr};
  TokenTable tokens;
  std::atomic<bool> shutting_down{false};
  std::atomic<int> calls_in_flight{0};  // admitted calls whose reactor is not done
  WorkerPool pool;
  Metrics metrics;

  void add_build(std::atomic<bool>* cancel);
  void remove_build(std::atomic<bool>* cancel);
  /// Sets shutting_down and cancels every running build. Returns how many were running.
  std::size_t cancel_builds();

 private:
  std::mutex builds_mutex_;
  std::set<std::atomic<bool>*> builds_;
};

class GrpcService final : public ::safetymap::v1::SafetyMap::CallbackService {
 public:
  explicit GrpcService(ServerState& state) : state_(state) {}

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

 private:
  ServerState& state_;
};

}  // namespace safetymap::server
