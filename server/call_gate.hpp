#pragma once
// What every call passes through, whichever transport brought it (gRPC reactors in
// server/grpc_service.cpp, the JSON API in server/http_api.cpp): the in-flight count that the
// shutdown waits for, the request's share of the memory reservation, and why a pool refused it.
#include <chrono>
#include <cstddef>
#include <optional>

#include <google/protobuf/message.h>
#include <grpcpp/support/status.h>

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

/// Why a pool did not take a call.
grpc::Status refused_status(const WorkerPool& pool, WorkerPool::Submitted why);

/// The status of a call refused because the server is shutting down.
grpc::Status shutting_down_status();

}  // namespace safetymap::server
