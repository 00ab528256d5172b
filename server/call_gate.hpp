#pragma once
// What every call passes through, whichever transport brought it (gRPC reactors in
// server/grpc_service.cpp, the JSON API in server/http_api.cpp): the in-flight count that the
// shutdown waits for, the request's share of the memory reservation, and why a pool refused it.
#include <chrono>
#include <cstddef>
#include <optional>
#include <type_traits>

#include <google/protobuf/message.h>
#include <grpcpp/support/status.h>

#include "rpc/methods.hpp"
#include "server/method_registry.hpp"
#include "server/server_state.hpp"

namespace safetymap::server {

/// Counts a call that arrived before the shutdown began as in flight for its whole life; later
/// calls are not counted and are refused with UNAVAILABLE.
class InFlight {
 public:
  explicit InFlight(ServerState& state) : state_(state) {
    ++state_.calls_in_flight;  // before reading shutting_down: the daemon reads in the other order
    admitted_ = !state_.shutting_down;
    if (!admitted_) --state_.calls_in_flight;
  }
  ~InFlight() {
    if (admitted_) --state_.calls_in_flight;
  }
  InFlight(const InFlight&) = delete;
  InFlight& operator=(const InFlight&) = delete;
  bool admitted() const { return admitted_; }

 private:
  ServerState& state_;
  bool admitted_;
};

/// The request's share of a call's reservation: its serialized size, about as much again for
/// the parsed objects. Held until the transport is done with the call, whatever the outcome.
inline std::size_t request_reservation(const google::protobuf::Message& request) {
  return 2 * request.ByteSizeLong();
}

/// The deadline of a call's database work (storage::DatabaseDeadline): the call's deadline less
/// kReplyMargin, so that a database that does not answer fails the call (UNAVAILABLE) while its
/// client still waits for the reply; nullopt for a call without a deadline (`call_deadline` is
/// system_clock's max(), as each transport gives it).
inline constexpr std::chrono::milliseconds kReplyMargin{100};
std::optional<std::chrono::steady_clock::time_point> database_deadline(
    std::chrono::system_clock::time_point call_deadline);

/// The registry's row of the method that takes a `Request` (looked up once).
template <typename Request>
const MethodRow& method_row_of() {
  static const MethodRow& row = method_row(rpc::method_of<Request>().name());
  return row;
}

/// Where a call of `request` runs, from its method's row: a QueryPoint batch of at most
/// kInlineBatch configurations runs inline when its robot is in memory (or the store is not
/// open yet: the call fails at once), so that nothing on the transport's thread waits.
template <typename Request>
RunOn run_on_of(const Request& request, [[maybe_unused]] const Handlers* handlers) {
  const MethodRow& row = method_row_of<Request>();
  if constexpr (std::is_same_v<Request, pb::QueryPointRequest>) {
    return run_on_for(row, static_cast<std::size_t>(request.configurations_size()),
                      !handlers || handlers->robot_cached(request.robot()));
  }
  return row.run_on;
}

/// The pool of `where` (kPool or kHeavyPool).
WorkerPool& pool_for(ServerState& state, RunOn where);

/// Why a pool did not take a call.
grpc::Status refused_status(const WorkerPool& pool, WorkerPool::Submitted why);

/// The status of a call refused because the server is shutting down.
grpc::Status shutting_down_status();

}  // namespace safetymap::server
