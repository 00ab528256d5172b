#pragma once
// What every call shares, whichever transport brought it (the gRPC reactors of
// server/grpc_service.cpp, the JSON API of server/http_api.cpp): the handlers, tokens, pools,
// admission, metrics, running builds, open streams and replies waiting for their client.
#include <atomic>
#include <chrono>
#include <cstddef>
#include <map>
#include <mutex>
#include <set>
#include <string>

#include "server/admission.hpp"
#include "server/auth.hpp"
#include "server/handlers.hpp"
#include "server/metrics.hpp"
#include "server/worker_pool.hpp"

namespace safetymap::server {

/// Ends one call early, whatever its transport (a gRPC call: its context's TryCancel): a
/// function and the call it ends, so that nothing is allocated per call.
struct CallCanceller {
  void (*cancel)(void* call) = nullptr;
  void* call = nullptr;
  void operator()() const { cancel(call); }
};

/// Calls that have finished but whose reply the client has not taken yet (a client that stops
/// reading holds its reply in the server). cancel_older_than() cancels those that waited too
/// long, which frees their replies and the memory they reserved. Each call brings its own list
/// entry: nothing is allocated per call.
class UnsentReplies {
 public:
  struct Entry {
    CallCanceller cancel;
    std::chrono::steady_clock::time_point since;
    Entry* prev = nullptr;
    Entry* next = nullptr;
    bool linked = false;
  };

  void add(Entry& entry, CallCanceller cancel);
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
  CallCanceller cancel_;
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
  /// `connection` is the stream's peer; `cancel` ends it (at shutdown).
  std::string open_stream(TrackedStream& stream, CallCanceller cancel,
                          const std::string& connection, const std::string& caller);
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

}  // namespace safetymap::server
