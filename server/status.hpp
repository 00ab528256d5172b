#pragma once
// The one place where exceptions become gRPC status codes, so that nothing escapes a handler
// as UNKNOWN. Call status_from_current_exception() inside a catch (...) block.
#include <cstddef>
#include <stdexcept>

#include <grpcpp/support/status.h>

#include "rpc/status_name.hpp"

namespace safetymap::server {

/// A request over a configured limit (batch size, samples, URDF bytes): RESOURCE_EXHAUSTED.
/// The message names the limit and its flag.
class LimitExceeded : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// The server cannot answer now (starting, shutting down): UNAVAILABLE, the client may retry.
class Unavailable : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// Maps the exception being handled to a status with its message.
grpc::Status status_from_current_exception();

/// The most bytes of a status message the server sends (gRPC carries it in a trailer, and
/// clients refuse trailers over 8 KiB by default).
inline constexpr std::size_t kMaxStatusMessageBytes = 2048;

/// `status` as it may leave the server: its message escaped (no control, format or
/// bidirectional characters, no invalid UTF-8) and cut to kMaxStatusMessageBytes at a UTF-8
/// boundary (engine::bounded_message). Every call's status passes through here.
grpc::Status bounded(const grpc::Status& status);

}  // namespace safetymap::server
