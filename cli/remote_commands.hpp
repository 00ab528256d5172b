#pragma once
// The CLI's remote commands: one per RPC of safetymap.v1.SafetyMap, plus `health`.
#include <iosfwd>
#include <string>

namespace safetymap::client {

/// True for robots, register, delete, build-map, map, payload, query, health.
bool is_remote_command(const std::string& command);

/// Runs `safetymap <command> [flags]` against a server; returns the process exit status
/// (0 ok, 1 the server refused or failed with the server's message, 2 usage).
int run_remote(const std::string& command, int argc, char** argv, int first, std::ostream& out,
               std::ostream& err);

/// One line per remote command, for the top-level usage.
std::string remote_usage();

}  // namespace safetymap::client
