#pragma once
// The safetymap.v1.SafetyMap callback service: one reactor per call that runs its handler
// (inline for short calls, on the worker pool for blocking ones), maps any exception to a
// status, logs one line and finishes. Cancellation and deadlines reach the handler as an
// atomic flag set from the reactor's OnCancel.
#include <atomic>
#include <chrono>
#include <map>
#include <mutex>
#include <set>
#include <string>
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

/// The bounds on StreamSpeedLimit streams (docs/reliability.md, "Memory and fairness").
struct StreamLimits {
  std::size_t per_caller = 256;     // open streams of one caller
  std::size_t per_connection = 32;  // open streams on one connection
  double idle_s = 10.0;             // from the stream's start to its first message
};

/// An open stream as ServerState tracks it (the stream's reactor derives from it): counted
/// against its caller's and its connection's caps until it is done, and ended if its first
/// message does not come within StreamLimits::idle_s.
class TrackedStream {
 public:
  /// Ends the stream for want of a first message; called once, by ServerState, with its streams'
  /// lock held (so that the reactor is not deleted meanwhile).
  virtual void end_idle() = 0;

 protected:
  ~TrackedStream() = default;

 private:
  friend class ServerState;
  grpc::CallbackServerContext* context_ = nullptr;
  std::string caller_, connection_;
  std::chrono::steady_clock::time_point opened_;
  bool tracked_ = false;         // counted, guarded by the streams' lock
  bool awaiting_first_ = false;  // no first message yet, guarded by the streams' lock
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
  /// open_stream counts a stream against its caller's and its connection's caps; it returns
  /// why it is refused (a cap is reached), or an empty string.
  StreamLimits stream_limits;  // set before the server starts
  std::string open_stream(TrackedStream& stream, grpc::CallbackServerContext* context,
                          const std::string& caller);
  /// The stream's first message came (or the stream ended before it): false if the stream was
  /// ended for idleness already, and must do nothing more.
  bool first_message(TrackedStream& stream);
  void close_stream(TrackedStream& stream);
  /// Ends the streams whose first message has not come within StreamLimits::idle_s; returns
  /// how many.
  std::size_t end_idle_streams();
  std::size_t cancel_streams();

 private:
  void uncount(TrackedStream& stream);

  std::mutex builds_mutex_;
  std::set<std::atomic<bool>*> builds_;
  // Recursive: ending a stream (Finish, TryCancel) may run its OnDone, and so close_stream, on
  // the same thread.
  std::recursive_mutex streams_mutex_;
  std::set<TrackedStream*> streams_;
  std::map<std::string, std::size_t> streams_per_caller_, streams_per_connection_;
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
