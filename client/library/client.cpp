#include "client/library/client.hpp"

#include <chrono>
#include <cstdint>
#include <utility>

#include <grpcpp/create_channel.h>
#include <grpcpp/security/credentials.h>
#include <grpcpp/support/channel_arguments.h>

#include "rpc/grpc_runtime.hpp"
#include "rpc/status_name.hpp"

namespace safetymap {
namespace {

void check_status(const grpc::Status& status) {
  if (!status.ok()) throw ClientError(status.error_code(), status.error_message());
}

}  // namespace

ClientError::ClientError(grpc::StatusCode code, std::string message)
    : std::runtime_error(std::string(rpc::status_code_name(code)) + ": " + message),
      code_(code),
      message_(std::move(message)) {}

const char* ClientError::code_name() const {
  return rpc::status_code_name(code_);
}

bool is_bearer_token(std::string_view token) {
  const std::size_t body = token.find_first_not_of(
      "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789-._~+/");
  if (body == 0) return false;
  return body == std::string_view::npos ||
         token.find_first_not_of('=', body) == std::string_view::npos;
}

std::shared_ptr<grpc::Channel> make_channel(const std::string& target,
                                            const ChannelOptions& options) {
  if (options.tls_cert_chain_pem.empty() != options.tls_private_key_pem.empty()) {
    throw ClientError(grpc::StatusCode::INVALID_ARGUMENT,
                      "tls_cert_chain_pem and tls_private_key_pem: give both or neither");
  }
  grpc::ChannelArguments arguments;
  arguments.SetMaxReceiveMessageSize(options.max_message_bytes);
  arguments.SetMaxSendMessageSize(options.max_message_bytes);
  rpc::set_balancing(target, arguments);
  std::shared_ptr<grpc::ChannelCredentials> credentials = grpc::InsecureChannelCredentials();
  if (options.tls || !options.tls_root_certs_pem.empty() || !options.tls_cert_chain_pem.empty()) {
    grpc::SslCredentialsOptions ssl;
    ssl.pem_root_certs = options.tls_root_certs_pem;
    ssl.pem_cert_chain = options.tls_cert_chain_pem;
    ssl.pem_private_key = options.tls_private_key_pem;
    credentials = grpc::SslCredentials(ssl);
    if (!options.tls_server_name.empty()) {
      arguments.SetSslTargetNameOverride(options.tls_server_name);
    }
  }
  return grpc::CreateCustomChannel(target, credentials, arguments);
}

Client::Client(std::string target, ClientOptions options)
    : target_(std::move(target)), options_(std::move(options)) {
  if (!options_.token.empty() && !is_bearer_token(options_.token)) {
    throw ClientError(grpc::StatusCode::INVALID_ARGUMENT,
                      "token: not a bearer token (letters, digits and -._~+/, then any '=')");
  }
  if (options_.deadline_s && !(*options_.deadline_s > 0)) {
    throw ClientError(grpc::StatusCode::INVALID_ARGUMENT,
                      "deadline_s: " + std::to_string(*options_.deadline_s) +
                          " must be a number of seconds > 0 (none: no deadline)");
  }
  channel_ = make_channel(target_, options_.channel);
  stub_ = v1::SafetyMap::NewStub(channel_);
}

std::unique_ptr<grpc::ClientContext> Client::new_stream_context() const {
  auto context = std::make_unique<grpc::ClientContext>();
  if (!options_.token.empty()) context->AddMetadata("authorization", "Bearer " + options_.token);
  return context;
}

std::unique_ptr<grpc::ClientContext> Client::new_context() const {
  auto context = new_stream_context();
  if (options_.deadline_s) {
    context->set_deadline(
        std::chrono::system_clock::now() +
        std::chrono::microseconds(static_cast<std::int64_t>(*options_.deadline_s * 1e6)));
  }
  return context;
}

Client::HealthStatus Client::health(const std::string& service) {
  auto health = grpc::health::v1::Health::NewStub(channel_);
  grpc::health::v1::HealthCheckRequest request;
  request.set_service(service);
  grpc::health::v1::HealthCheckResponse reply;
  check_status(health->Check(new_context().get(), request, &reply));
  return reply.status();
}

std::vector<v1::Robot> Client::robots() {
  v1::ListRobotsResponse reply;
  check_status(stub_->ListRobots(new_context().get(), v1::ListRobotsRequest(), &reply));
  return {reply.robots().begin(), reply.robots().end()};
}

v1::Robot Client::robot(const std::string& name_or_id) {
  v1::GetRobotRequest request;
  request.set_robot(name_or_id);
  v1::GetRobotResponse reply;
  check_status(stub_->GetRobot(new_context().get(), request, &reply));
  return reply.robot();
}

v1::Robot Client::register_robot(const v1::RegisterRobotRequest& request) {
  v1::RegisterRobotResponse reply;
  check_status(stub_->RegisterRobot(new_context().get(), request, &reply));
  return reply.robot();
}

v1::QueryPointResponse Client::query(const v1::QueryPointRequest& request) {
  v1::QueryPointResponse reply;
  check_status(stub_->QueryPoint(new_context().get(), request, &reply));
  return reply;
}

v1::UpdatePayloadResponse Client::update_payload(const v1::UpdatePayloadRequest& request) {
  v1::UpdatePayloadResponse reply;
  check_status(stub_->UpdatePayload(new_context().get(), request, &reply));
  return reply;
}

v1::CheckTrajectoryResponse Client::check_trajectory(const v1::CheckTrajectoryRequest& request) {
  v1::CheckTrajectoryResponse reply;
  check_status(stub_->CheckTrajectory(new_context().get(), request, &reply));
  return reply;
}

std::unique_ptr<SpeedLimitStream> Client::stream_speed_limit(const v1::SpeedLimitSetup& setup) {
  if (setup.robot().empty()) {
    throw ClientError(grpc::StatusCode::INVALID_ARGUMENT,
                      "setup.robot: empty; give the robot's name or id");
  }
  return std::unique_ptr<SpeedLimitStream>(
      new SpeedLimitStream(new_stream_context(), *stub_, setup));
}

SpeedLimitStream::SpeedLimitStream(std::unique_ptr<grpc::ClientContext> context,
                                   v1::SafetyMap::Stub& stub, const v1::SpeedLimitSetup& setup)
    : context_(std::move(context)), stream_(stub.StreamSpeedLimit(context_.get())) {
  *request_.mutable_setup() = setup;
}

SpeedLimitStream::~SpeedLimitStream() {
  if (!open_) return;
  context_->TryCancel();
  stream_->Finish();  // CANCELLED, by us
}

void SpeedLimitStream::change_setup(const v1::SpeedLimitSetup& setup) {
  *request_.mutable_setup() = setup;
}

const v1::SpeedLimitResponse& SpeedLimitStream::next(std::span<const double> q_rad,
                                                     std::span<const double> qd_radps) {
  if (!open_) {
    throw ClientError(grpc::StatusCode::FAILED_PRECONDITION,
                      "the speed-limit stream is closed; open a new one");
  }
  request_.set_sequence(sequence_ + 1);
  request_.mutable_joint_positions_rad()->Assign(q_rad.begin(), q_rad.end());
  request_.mutable_joint_velocities_radps()->Assign(qd_radps.begin(), qd_radps.end());
  if (!stream_->Write(request_)) fail();
  ++sequence_;
  request_.clear_setup();
  if (!stream_->Read(&reply_)) fail();
  if (reply_.sequence() != sequence_) {
    open_ = false;
    context_->TryCancel();
    stream_->Finish();
    throw ClientError(grpc::StatusCode::INTERNAL,
                      "the speed-limit stream answered state " + std::to_string(reply_.sequence()) +
                          " where state " + std::to_string(sequence_) + " was sent");
  }
  return reply_;
}

void SpeedLimitStream::fail() {
  open_ = false;
  const grpc::Status status = stream_->Finish();
  if (!status.ok()) throw ClientError(status.error_code(), status.error_message());
  throw ClientError(
      grpc::StatusCode::INTERNAL,
      "the speed-limit stream ended without an answer to state " + std::to_string(sequence_));
}

void SpeedLimitStream::close() {
  if (!open_) return;
  open_ = false;
  stream_->WritesDone();
  check_status(stream_->Finish());
}

v1::BuildResult Client::build_map(const v1::BuildMapRequest& request,
                                  const ProgressCallback& on_progress) {
  const auto context = new_context();
  auto reader = stub_->BuildMap(context.get(), request);
  v1::BuildMapResponse message;
  std::optional<v1::BuildResult> result;
  while (reader->Read(&message)) {
    if (message.has_progress() && on_progress) {
      try {
        on_progress(message.progress());
      } catch (...) {  // the caller gave up: stop the build, end the call, pass the error on
        context->TryCancel();
        while (reader->Read(&message)) {
        }
        reader->Finish();
        throw;
      }
    }
    if (message.has_result()) result = message.result();
  }
  check_status(reader->Finish());
  if (!result) {
    throw ClientError(grpc::StatusCode::INTERNAL, "BuildMap ended without a result message");
  }
  return *result;
}

}  // namespace safetymap
