#pragma once
// safetymap::Client, the C++ client library of safetymapd (installed as SafetyMap::client,
// docs/clients.md): a channel with optional TLS and bearer token, one method per RPC returning
// the reply message, and every failed call thrown as a ClientError with its status code.
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <span>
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

/// StreamSpeedLimit for a controller's loop (docs/clients.md): one state in, its speed limit
/// out, in lockstep. The request and reply messages are reused, so a state costs no allocation
/// once the first has sized them. Made by Client::stream_speed_limit; not thread-safe (one
/// loop per stream). The stream has no deadline (it lives as long as the loop); the server ends
/// it after its --stream-idle-seconds without a message.
class SpeedLimitStream {
 public:
  SpeedLimitStream(const SpeedLimitStream&) = delete;
  SpeedLimitStream& operator=(const SpeedLimitStream&) = delete;
  ~SpeedLimitStream();  // a stream still open is cancelled

  /// The speed limit at joint positions `q_rad` and velocities `qd_radps` (the robot's units:
  /// m and m/s for prismatic joints). The reply stays valid until the next call. Throws
  /// ClientError with the server's status when it ended the stream (a bad state is
  /// INVALID_ARGUMENT naming the message and the field), and FAILED_PRECONDITION once closed.
  const v1::SpeedLimitResponse& next(std::span<const double> q_rad,
                                     std::span<const double> qd_radps);
  /// A new setup (robot, payload, points, regions) for the states after it; sent with the
  /// next state, whose reply lists the new points and warnings.
  void change_setup(const v1::SpeedLimitSetup& setup);
  /// Ends the stream: half-closes it and throws ClientError unless the server ends it OK.
  void close();
  /// States sent so far (each reply echoes its state's number).
  std::uint64_t sent() const { return sequence_; }

 private:
  friend class Client;
  using Stream = grpc::ClientReaderWriter<v1::SpeedLimitRequest, v1::SpeedLimitResponse>;
  SpeedLimitStream(std::unique_ptr<grpc::ClientContext> context, v1::SafetyMap::Stub& stub,
                   const v1::SpeedLimitSetup& setup);
  [[noreturn]] void fail();  // the server's status, after the stream broke

  std::unique_ptr<grpc::ClientContext> context_;
  std::unique_ptr<Stream> stream_;
  v1::SpeedLimitRequest request_;
  v1::SpeedLimitResponse reply_;
  std::uint64_t sequence_ = 0;
  bool open_ = true;
};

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
  /// RegisterRobot (admin role): a URDF with its link capsules and link regions; returns the
  /// stored robot with its link shapes (the URDF's collision primitives and the capsules).
  v1::Robot register_robot(const v1::RegisterRobotRequest& request);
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
  /// StreamSpeedLimit: a stream of states, each answered with its speed limit (scaling, the
  /// limiting point, joint_scaling), under `setup` (docs/api.md, StreamSpeedLimit). Throws
  /// ClientError(INVALID_ARGUMENT) for a setup without a robot; the server checks the rest at
  /// the first state.
  std::unique_ptr<SpeedLimitStream> stream_speed_limit(const v1::SpeedLimitSetup& setup);

  /// For the calls without a method here: the channel, and a context with the client's
  /// deadline and token.
  const std::shared_ptr<grpc::Channel>& channel() const { return channel_; }
  v1::SafetyMap::Stub& stub() { return *stub_; }
  std::unique_ptr<grpc::ClientContext> new_context() const;
  /// The same without the deadline (streams that live as long as their caller).
  std::unique_ptr<grpc::ClientContext> new_stream_context() const;
  const std::string& target() const { return target_; }

 private:
  std::string target_;
  ClientOptions options_;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<v1::SafetyMap::Stub> stub_;
};

}  // namespace safetymap
