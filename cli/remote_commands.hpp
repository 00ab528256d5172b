#pragma once
// The CLI's remote commands: one per RPC of safetymap.v1.SafetyMap, plus `health`.
#include <iosfwd>

#include "cli/commands.hpp"

namespace safetymap::client {

/// Runs the remote `command` on argv[first...] against a server; returns the process exit
/// status (0 ok, 1 the server refused or failed with the server's message, 2 usage).
int run_remote(const Command& command, int argc, char** argv, int first, std::ostream& out,
               std::ostream& err);

/// Each remote command's flags and function, for its row of command_table().
namespace remote {
CommandBody robots();
CommandBody register_robot();
CommandBody delete_robot();
CommandBody build_map();
CommandBody map();
CommandBody samples();
CommandBody payload();
CommandBody regions();
CommandBody query();
CommandBody check_trajectory();
CommandBody health();
CommandBody plot();
}  // namespace remote

}  // namespace safetymap::client
