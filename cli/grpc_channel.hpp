#pragma once
// Connection flags shared by every remote command: --server, --deadline, --request-id, TLS and
// the bearer token (--token or SAFETYMAP_TOKEN).
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <grpcpp/channel.h>
#include <grpcpp/client_context.h>

#include "cli/flags/cli_args.hpp"

namespace safetymap::client {

struct Connection {
  std::string server = "127.0.0.1:50051";
  std::optional<double> deadline_s;  // none: wait as long as it takes
  std::string request_id;            // sent as x-request-id; empty: a fresh one per call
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

/// Sets the call's deadline (if any), its authorization metadata (if a token is given) and its
/// x-request-id; returns the id sent.
std::string prepare_call(const Connection& connection, grpc::ClientContext& context);

/// For a call that failed on the connection rather than in the server: a hint at the likely
/// cause, as "; hint: ..." (a plain-text client at a TLS server sees only "Socket closed"; a TLS
/// client at a plain-text server sees a handshake failure). Empty otherwise.
std::string connection_hint(const Connection& connection, const grpc::Status& status);

/// A fresh request id: 32 random hex digits.
std::string new_request_id();

}  // namespace safetymap::client
