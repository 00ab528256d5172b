#pragma once
// The JSON API: every method of safetymap.v1.SafetyMap at POST /v1/<Method>, its request and
// reply in proto3's JSON mapping (docs/api.md, "JSON API"). Each call goes through the same
// steps as a gRPC call: the shutdown gate, the caller's bearer token and role, the memory
// reservation of server/admission.hpp, the same worker pools and the same handlers (and so the
// same field checks and limits). A failed call answers the HTTP status that Google's API design
// guide gives its gRPC code, with {"code": HTTP, "status": "GRPC_NAME", "message": "..."}.
// BuildMap streams Server-Sent Events; ExportSamples streams newline-delimited JSON.
#include <cstddef>
#include <functional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include <google/protobuf/descriptor.h>
#include <google/protobuf/message.h>
#include <grpcpp/support/status.h>

#include "server/admission.hpp"
#include "server/method_registry.hpp"

namespace httplib {
struct Request;
struct Response;
}  // namespace httplib

namespace safetymap::server {

class ServerState;

/// The HTTP status for a gRPC code (Google's API design guide, "Handling errors").
int http_status_of(grpc::StatusCode code);

/// The JSON error body of a failed call: {"code": http, "status": "NAME", "message": "..."}.
std::string json_error_body(const grpc::Status& status);

/// A reply as proto3 JSON with every field (the JSON API's printing), each element of a top-level
/// repeated message field printed alone, so that protobuf's tree of every value (about 110 times
/// the binary size) is built per element, not for the whole reply: the same bytes as printing
/// the message at once. `reserve(bytes)` is called before each step with what it will hold (it
/// may throw to refuse). `message` is left as it was.
std::string reply_to_json(google::protobuf::Message& message,
                          const std::function<void(std::size_t)>& reserve);

/// The methods the JSON API serves, by name.
std::vector<std::string> json_api_methods();

/// Throws std::logic_error naming every row of `rows` (the method registry's, held to the service
/// descriptor by check_method_registry) the JSON API does not serve and every method it serves
/// that has no row. safetymapd checks it when the HTTP endpoint starts.
void check_json_api_table(std::span<const MethodRow> rows);

/// Cancels every JSON API call running on a worker pool (they end CANCELLED, or UNAVAILABLE
/// once the shutdown began); the daemon calls it when the shutdown's grace period is over, as
/// gRPC then cancels its calls. Returns how many were running. Builds are cancelled at the
/// shutdown's start, as over gRPC (ServerState::cancel_builds).
std::size_t cancel_json_api_calls();

/// Binds `ticket` to the memory budget of `req`'s connection (its address and port: the token is
/// not checked yet), for the request's body as it arrives.
void open_body_ticket(ServerState& state, const httplib::Request& req, Admission::Ticket& ticket);

/// Whether `path` is "/v1/<Method>" for a method of the service.
bool json_api_serves(const std::string& path);

/// Answers POST /v1/<Method> for `path` once the request's body is in `req.body`; false, and
/// nothing done, when the path names no method of the service.
bool serve_json_api(ServerState& state, const httplib::Request& req, httplib::Response& res);

}  // namespace safetymap::server
