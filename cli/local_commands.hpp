#pragma once
// `safetymap local ...`: the engine run in-process, no server.
#include <iosfwd>
#include <string>

namespace safetymap::client {

/// Runs `safetymap local <command> [flags]`; returns the process exit status.
/// `--help` anywhere after the command prints its flags to `out` and returns 0.
int run_local(int argc, char** argv, int first, std::ostream& out, std::ostream& err);

/// One line per local command, for the usage texts.
std::string local_usage();

}  // namespace safetymap::client
