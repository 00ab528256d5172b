#pragma once
// The CLI's one command table: every command, local or remote, one row each with its name, its
// kind, its summary, its flags and its function. The usage texts and main's dispatch come from
// it (cli/commands.cpp); the commands themselves are in cli/local_commands.cpp and
// cli/remote_commands.cpp.
#include <functional>
#include <iosfwd>
#include <string>
#include <vector>

#include "cli/flags/cli_args.hpp"

namespace safetymap::client {

/// `safetymap local NAME`: in-process from a URDF; `safetymap NAME`: a call to safetymapd.
enum class Where { kLocal, kRemote };

using CommandFunction = std::function<int(const Args&, std::ostream&, std::ostream&)>;

/// What a command takes and does: its flags and its function.
struct CommandBody {
  std::vector<FlagSpec> flags;
  CommandFunction run;
};

struct Command {
  const char* name;
  Where where;
  const char* summary;
  CommandBody body;
  /// A local command that `safetymap NAME` also runs, without `local` (migrate: no server).
  bool also_top_level = false;
};

/// Every command, in the order the usage lists them.
const std::vector<Command>& command_table();

/// `safetymap ARGS...`: the command that argv names, or the usage; returns the exit status.
int run_cli(int argc, char** argv, std::ostream& out, std::ostream& err);

}  // namespace safetymap::client
