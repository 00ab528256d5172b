#pragma once
// Connection flags shared by every remote command: --server, --deadline, TLS and the bearer
// token (--token or SAFETYMAP_TOKEN).
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <grpcpp/channel.h>
#include <grpcpp/client_context.h>

#include "client/cli_args.hpp"

namespace safetymap::client {

struct Connection {
  std::string server = "127.0.0.1:50051";
  std::optional<double> deadline_s;  // none: wait as long as it takes
  bool tls = false;
  std::string tls_ca, tls_cert, tls_key, tls_server_name;
  std::string token;  // sent as `authorization: Bearer <token>`; never printed
};

/// The flags Connection reads (append them to a command's flags).
std::vector<FlagSpec> connection_flags();

/// Reads the connection flags; `default_deadline_s` applies when --deadline is not given
/// (--deadline 0 means no deadline).
Connection connection_from(const Args& args, std::optional<double> default_deadline_s);

std::shared_ptr<grpc::Channel> make_channel(const Connection& connection);

/// Sets the call's deadline (if any) and its authorization metadata (if a token is given).
void prepare_context(const Connection& connection, grpc::ClientContext& context);

}  // namespace safetymap::client
