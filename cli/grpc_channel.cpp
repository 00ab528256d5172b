#include "cli/grpc_channel.hpp"

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <random>
#include <sstream>

#include "client/library/client.hpp"

namespace safetymap::client {
namespace {

std::string read_pem(const std::string& path, const std::string& flag) {
  return read_flag_file(path, flag, std::size_t{1} << 20);
}

}  // namespace

std::vector<FlagSpec> connection_flags() {
  return {
      {"server", true, false,
       "host:port of safetymapd (default 127.0.0.1:50051); dns:///name:port or "
       "ipv4:a:port,b:port spread the calls over every address (round robin)"},
      {"deadline", true, false, "seconds the call may take (0: none)"},
      {"request-id", true, false,
       "x-request-id sent with every call (default: a fresh random id per call)"},
      {"tls", false, false, "connect with TLS (system roots unless --tls-ca)"},
      {"tls-ca", true, false, "PEM CA bundle that signed the server certificate (implies --tls)"},
      {"tls-cert", true, false, "PEM client certificate for mutual TLS (implies --tls)"},
      {"tls-key", true, false, "PEM client private key for mutual TLS"},
      {"tls-server-name", true, false, "expected server name in its certificate"},
      {"token", true, false,
       "bearer token for a server with --tokens-file (default: $SAFETYMAP_TOKEN, which other "
       "users cannot see in the process list)"},
  };
}

Connection connection_from(const Args& args, std::optional<double> default_deadline_s) {
  Connection c;
  c.server = args.get("server").value_or(c.server);
  c.deadline_s = default_deadline_s;
  if (const auto d = args.number("deadline")) {
    if (!(*d >= 0)) throw UsageError("--deadline: must be a number of seconds >= 0");
    c.deadline_s = *d > 0 ? std::optional(*d) : std::nullopt;
  }
  c.request_id = args.get("request-id").value_or("");
  if (c.request_id.size() > 128 || c.request_id.find_first_of("\r\n") != std::string::npos) {
    throw UsageError("--request-id: '" + c.request_id +
                     "' must be at most 128 characters on one line");
  }
  c.tls_ca = args.get("tls-ca").value_or("");
  c.tls_cert = args.get("tls-cert").value_or("");
  c.tls_key = args.get("tls-key").value_or("");
  c.tls_server_name = args.get("tls-server-name").value_or("");
  c.tls = args.has("tls") || !c.tls_ca.empty() || !c.tls_cert.empty();
  if (c.tls_cert.empty() != c.tls_key.empty())
    throw UsageError("give --tls-cert and --tls-key together");
  const char* from_env = std::getenv("SAFETYMAP_TOKEN");
  c.token = args.get("token").value_or(from_env ? from_env : "");
  if (!c.token.empty() && !is_bearer_token(c.token)) {
    throw UsageError(std::string(args.has("token") ? "--token" : "SAFETYMAP_TOKEN") +
                     ": not a bearer token (letters, digits and -._~+/, then any '=')");
  }
  return c;
}

std::shared_ptr<grpc::Channel> make_channel(const Connection& c) {
  ChannelOptions options;
  options.tls = c.tls;
  if (c.tls) {
    if (!c.tls_ca.empty()) options.tls_root_certs_pem = read_pem(c.tls_ca, "--tls-ca");
    if (!c.tls_cert.empty()) {
      options.tls_cert_chain_pem = read_pem(c.tls_cert, "--tls-cert");
      options.tls_private_key_pem = read_pem(c.tls_key, "--tls-key");
    }
    options.tls_server_name = c.tls_server_name;
  }
  return safetymap::make_channel(c.server, options);
}

std::string new_request_id() {
  thread_local std::mt19937_64 random{std::random_device{}()};
  char buffer[33];
  std::snprintf(buffer, sizeof(buffer), "%016llx%016llx", static_cast<unsigned long long>(random()),
                static_cast<unsigned long long>(random()));
  return buffer;
}

std::string prepare_call(const Connection& c, grpc::ClientContext& context) {
  if (c.deadline_s) {
    context.set_deadline(std::chrono::system_clock::now() +
                         std::chrono::microseconds(static_cast<std::int64_t>(*c.deadline_s * 1e6)));
  }
  if (!c.token.empty()) context.AddMetadata("authorization", "Bearer " + c.token);
  std::string id = c.request_id.empty() ? new_request_id() : c.request_id;
  context.AddMetadata("x-request-id", id);
  return id;
}

std::string connection_hint(const Connection& c, const grpc::Status& status) {
  if (status.error_code() != grpc::StatusCode::UNAVAILABLE) return {};
  const std::string& message = status.error_message();
  if (!c.tls && message.find("Socket closed") != std::string::npos) {
    return "; hint: the server at " + c.server +
           " closed the connection, as a TLS server does to a plain-text client: if it uses "
           "TLS, add --tls (with --tls-ca for a private CA)";
  }
  if (c.tls && (message.find("andshake") != std::string::npos ||
                message.find("WRONG_VERSION_NUMBER") != std::string::npos)) {
    return "; hint: the TLS handshake with " + c.server +
           " failed: if the server does not use TLS, drop --tls; otherwise check --tls-ca and "
           "--tls-server-name against its certificate";
  }
  return {};
}

}  // namespace safetymap::client
