#pragma once
// The safetymap.v1.SafetyMap callback service: one reactor per call that runs its handler
// (inline for short calls, on the worker pool for blocking ones), maps any exception to a
// status, logs one line and finishes. Cancellation and deadlines reach the handler as an
// atomic flag set from the reactor's OnCancel.
#include <atomic>
#include <chrono>
#include <mutex>
#include <set>
#include <vector>

#include <grpcpp/support/message_allocator.h>

#include "safetymap/v1/safetymap.grpc.pb.h"
#include "server/admission.hpp"
#include "server/auth.hpp"
#include "server/handlers.hpp"
#include "server/metrics.hpp"
#include "server/worker_pool.hpp"

namespace safetymap::server {

/// Calls that have finished but whose reply the client has not taken yet (a client that stops
/// reading holds its reply in the server). cancel_older_than() cancels those that waited too
/// long, which frees their replies and the memory they reserved. Each call brings its own list
/// entry: nothing is allocated per call.
class UnsentReplies {
 public:
  struct Entry {
    grpc::CallbackServerContext* context = nullptr;
    std::chrono::steady_clock::time_point since;
    Entry* prev = nullptr;
    Entry* next = nullptr;
    bool linked = false;
  };

  void add(Entry& entry, grpc::CallbackServerContext* context);
  void remove(Entry& entry);
  /// Cancels the calls whose reply has waited longer than `age`; returns how many.
  std::size_t cancel_older_than(std::chrono::steady_clock::duration age);
  std::size_t size() const;

 private:
  void unlink(Entry& entry);

  // Recursive: TryCancel may run the call's OnDone (and so remove()) on the cancelling thread.
  mutable std::recursive_mutex mutex_;
  Entry* oldest_ = nullptr;
  Entry* newest_ = nullptr;
  std::size_t size_ = 0;
};

/// What every reactor shares: the handlers (null until the store is open), the tokens (set
/// before the server starts), the pools, admission, the metrics and the cancel flags of running
/// map builds (cancelled on shutdown).
class ServerState {
 public:
  ServerState(const WorkerPoolOptions& pool_options, const WorkerPoolOptions& heavy_options,
              const AdmissionLimits& limits)
      : pool(pool_options), heavy_pool(heavy_options), admission(limits) {}

  std::atomic<Handlers*> handlers{nullptr};
  TokenTable tokens;
  std::atomic<bool> shutting_down{false};
  std::atomic<int> calls_in_flight{0};  // admitted calls whose reactor is not done
  WorkerPool pool;        // calls that block on the database, larger QueryPoint batches
  WorkerPool heavy_pool;  // map builds, GetMap, UpdatePayload
  Admission admission;
  UnsentReplies unsent;
  Metrics metrics;

  void add_build(std::atomic<bool>* cancel);
  void remove_build(std::atomic<bool>* cancel);
  /// Sets shutting_down and cancels every running build. Returns how many were running.
  std::size_t cancel_builds();
  /// Open streams (StreamSpeedLimit), cancelled at shutdown: a controller's stream has no end.
  void add_stream(grpc::CallbackServerContext* context);
  void remove_stream(grpc::CallbackServerContext* context);
  std::size_t cancel_streams();

 private:
  std::mutex builds_mutex_;
  std::set<std::atomic<bool>*> builds_;
  std::mutex streams_mutex_;
  std::set<grpc::CallbackServerContext*> streams_;
};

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

 private:
  ServerState& state_;
  QueryPointArenas query_arenas_;
};

}  // namespace safetymap::server
