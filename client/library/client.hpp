#pragma once
// safetymap::Client, the C++ client library of safetymapd (installed as SafetyMap::client,
// docs/clients.md): a channel with optional TLS and bearer token, one method per RPC returning
// the reply message, and every failed call thrown as a ClientError with its status code.
#include <functional>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

#include <grpcpp/channel.h>
#include <grpcpp/client_context.h>
#include <grpcpp/support/status.h>

#include "grpc/health/v1/health.grpc.pb.h"
#include "safetymap/v1/safetymap.grpc.pb.h"

namespace safetymap {

/// How a Client reaches the server. PEM texts, not file names: the caller reads them.
struct ChannelOptions {
  bool tls = false;                 // implied by any PEM below
  std::string tls_root_certs_pem;   // the CA that signed the server; empty: the system roots
  std::string tls_cert_chain_pem;   // mutual TLS: the client certificate ...
  std::string tls_private_key_pem;  // ... and its key (both or neither)
  std::string tls_server_name;      // the name expected in the server certificate; empty: target
  int max_message_bytes = 256 << 20;
};

struct ClientOptions {
  ChannelOptions channel;
  std::string token;                 // sent as `authorization: Bearer <token>`; empty: none
  std::optional<double> deadline_s;  // per call; none: a call may take as long as it needs
};

/// A failed call: the gRPC status code and the server's message. what() is
/// "<CODE_NAME>: <message>".
class ClientError : public std::runtime_error {
 public:
  ClientError(grpc::StatusCode code, std::string message);
  grpc::StatusCode code() const { return code_; }
  const char* code_name() const;  // "INVALID_ARGUMENT", ...
  const std::string& message() const { return message_; }

 private:
  grpc::StatusCode code_;
  std::string message_;
};

/// RFC 6750 b64token: letters, digits and -._~+/, then any number of '='.
bool is_bearer_token(std::string_view token);

/// A channel to `target` (host:port; dns:///name:port or ipv4:a:p,b:p spread the calls over
/// every address, round robin). Throws ClientError(INVALID_ARGUMENT) for a client certificate
/// without its key or the reverse.
std::shared_ptr<grpc::Channel> make_channel(const std::string& target,
                                            const ChannelOptions& options);

class Client {
 public:
  using HealthStatus = grpc::health::v1::HealthCheckResponse::ServingStatus;
  using ProgressCallback = std::function<void(const v1::BuildProgress&)>;

  /// Connects lazily (the first call opens the channel). Throws ClientError(INVALID_ARGUMENT)
  /// for a token that cannot travel as a bearer token or inconsistent TLS options.
  explicit Client(std::string target, ClientOptions options = {});

  /// grpc.health.v1 Check of `service` (empty: the whole server).
  HealthStatus health(const std::string& service = "");
  /// Every registered robot.
  std::vector<v1::Robot> robots();
  v1::Robot robot(const std::string& name_or_id);
  /// QueryPoint: reflected masses, velocities and safe velocities per configuration.
  v1::QueryPointResponse query(const v1::QueryPointRequest& request);
  /// UpdatePayload: a payload and points of interest on a stored map.
  v1::UpdatePayloadResponse update_payload(const v1::UpdatePayloadRequest& request);
  /// BuildMap to its end: `on_progress` sees every progress message; returns the result.
  v1::BuildResult build_map(const v1::BuildMapRequest& request,
                            const ProgressCallback& on_progress = {});
  /// CheckTrajectory: a joint trajectory checked against ISO/TS 15066 (docs/trajectory.md);
  /// iso_scaling is the planner's velocity scaling factor, retimed the path within every limit.
  v1::CheckTrajectoryResponse check_trajectory(const v1::CheckTrajectoryRequest& request);

  /// For the calls without a method here: the channel, and a context with the client's
  /// deadline and token.
  const std::shared_ptr<grpc::Channel>& channel() const { return channel_; }
  v1::SafetyMap::Stub& stub() { return *stub_; }
  std::unique_ptr<grpc::ClientContext> new_context() const;
  const std::string& target() const { return target_; }

 private:
  std::string target_;
  ClientOptions options_;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<v1::SafetyMap::Stub> stub_;
};

}  // namespace safetymap
