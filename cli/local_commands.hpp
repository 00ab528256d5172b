#pragma once
// `safetymap local ...`: the engine run in-process, no server.
#include <iosfwd>

#include "cli/commands.hpp"

namespace safetymap::client {

/// Runs the local `command` on argv[first...]; returns the process exit status (errors are
/// printed as `safetymap local NAME: ...`). A database that --db or --to creates is removed when
/// the command fails.
int run_local(const Command& command, int argc, char** argv, int first, std::ostream& out,
              std::ostream& err);

/// Each local command's flags and function, for its row of command_table().
namespace local {
CommandBody inspect();
CommandBody query();
CommandBody check_trajectory();
CommandBody build_map();
CommandBody payload_map();
CommandBody regions();
CommandBody map();
CommandBody samples();
CommandBody plot();
CommandBody minimize_mass();
CommandBody migrate();
}  // namespace local

}  // namespace safetymap::client
