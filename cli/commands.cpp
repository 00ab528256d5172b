#include "cli/commands.hpp"

#include <iostream>
#include <string>

#include "cli/local_commands.hpp"
#include "cli/remote_commands.hpp"

namespace safetymap::client {
namespace {

constexpr Where kLocal = Where::kLocal;
constexpr Where kRemote = Where::kRemote;

// One line per command of `where`, the summaries aligned at `column`.
std::string usage_lines(Where where, std::size_t column) {
  std::string out;
  for (const Command& c : command_table()) {
    if (c.where != where) continue;
    const std::string name = c.name;
    out += "  " + name + std::string(name.size() < column ? column - name.size() : 1, ' ') +
           c.summary + "\n";
  }
  return out;
}

std::string local_usage() {
  return usage_lines(kLocal, 15);
}

const Command* find_command(const std::string& name, Where where) {
  for (const Command& c : command_table()) {
    if (c.where == where && name == c.name) return &c;
  }
  return nullptr;
}

bool asks_for_help(int argc, char** argv, int first) {
  for (int i = first; i < argc; ++i) {
    if (std::string(argv[i]) == "--help") return true;
  }
  return false;
}

// `command` on argv[first...]: its flags with --help, else its run.
int run_command(const Command& command, const std::string& invoked_as, int argc, char** argv,
                int first, std::ostream& out, std::ostream& err) {
  if (asks_for_help(argc, argv, first)) {
    out << usage(invoked_as, command.body.flags);
    return 0;
  }
  return command.where == kLocal ? run_local(command, argc, argv, first, out, err)
                                 : run_remote(command, argc, argv, first, out, err);
}

// `safetymap local [COMMAND]`.
int run_local_group(int argc, char** argv, std::ostream& out, std::ostream& err) {
  const std::string name = argc > 2 ? argv[2] : "";
  if (const Command* c = find_command(name, kLocal)) {
    return run_command(*c, "safetymap local " + name, argc, argv, 3, out, err);
  }
  const bool help = name == "--help" || name == "help";
  (help ? out : err) << "usage: safetymap local <command> [flags]   (safetymap local <command> "
                        "--help for its flags)\n"
                     << local_usage();
  if (!help && !name.empty()) err << "safetymap local: unknown command '" << name << "'\n";
  return help ? 0 : 2;
}

}  // namespace

const std::vector<Command>& command_table() {
  static const std::vector<Command> table = {
      {"inspect", kLocal, "kinematics, Jacobian, mass matrix and reflected mass of configurations",
       local::inspect()},
      {"query", kLocal,
       "reflected mass and maximum velocities, with a payload and points of interest",
       local::query()},
      {"check-trajectory", kLocal,
       "check a joint trajectory against ISO/TS 15066: per point speed against permitted speed, "
       "the velocity scaling factor and the retimed trajectory",
       local::check_trajectory()},
      {"build-map", kLocal, "build (or fetch) a Safety Map in a SQLite file and print its cuboids",
       local::build_map()},
      {"payload-map", kLocal, "apply a payload to a stored map", local::payload_map()},
      {"regions", kLocal,
       "the ISO/TS 15066 body regions with their limits (the same bytes as `safetymap regions`)",
       local::regions()},
      {"map", kLocal,
       "one view of a stored map as CSV (the same bytes as `safetymap map --view` of the server)",
       local::map()},
      {"samples", kLocal,
       "every sample of a stored map: q, tip position, and per direction the reflected "
       "mass, omega_zero and omega_free (CSV or JSON, streamed)",
       local::samples()},
      {"plot", kLocal, "draw a stored map (SVG): one cuboid, or the grid projections",
       local::plot()},
      {"minimize-mass", kLocal, "lowest reflected mass over the self-motion of a redundant arm",
       local::minimize_mass()},
      {"migrate", kLocal,
       "copy every robot and map of one database into another, verifying each map's checksum "
       "(also `safetymap migrate`)",
       local::migrate(), /*also_top_level=*/true},
      {"robots", kRemote, "list robots, or show one with --robot", remote::robots()},
      {"register", kRemote, "register a robot from a URDF file", remote::register_robot()},
      {"delete", kRemote, "delete a robot and its maps", remote::delete_robot()},
      {"build-map", kRemote, "build (or fetch) a robot's Safety Map, with a progress bar on stderr",
       remote::build_map()},
      {"map", kRemote, "show a stored map: cuboids, directions and ISO/TS 15066 figures",
       remote::map()},
      {"samples", kRemote,
       "every sample of a stored map: q, tip position, and per direction the reflected mass, "
       "omega_zero and omega_free (CSV or JSON, streamed)",
       remote::samples()},
      {"payload", kRemote, "apply a payload to a stored map", remote::payload()},
      {"regions", kRemote,
       "the ISO/TS 15066 body regions the service takes, with their limits (same output as "
       "local regions)",
       remote::regions()},
      {"query", kRemote,
       "query configurations (same flags and JSON as local query, with --robot NAME_OR_ID)",
       remote::query()},
      {"check-trajectory", kRemote,
       "check a joint trajectory against ISO/TS 15066 (same flags and output as local "
       "check-trajectory, with --robot NAME_OR_ID)",
       remote::check_trajectory()},
      {"health", kRemote, "check the server's grpc.health.v1 status (exit 0 when SERVING)",
       remote::health()},
      {"plot", kRemote,
       "draw the Safety Map picture of one cuboid (SVG) from server data, as local plot does",
       remote::plot()},
  };
  return table;
}

int run_cli(int argc, char** argv, std::ostream& out, std::ostream& err) {
  const std::string name = argc > 1 ? argv[1] : "";
  if (name == "local") return run_local_group(argc, argv, out, err);
  if (const Command* c = find_command(name, kRemote)) {
    return run_command(*c, "safetymap " + name, argc, argv, 2, out, err);
  }
  if (const Command* c = find_command(name, kLocal); c && c->also_top_level) {
    return run_command(*c, "safetymap " + name, argc, argv, 2, out, err);
  }
  const bool help = name == "--help" || name == "help";
  std::ostream& shown = help ? out : err;
  shown << "usage: safetymap <command> [flags]   (safetymap <command> --help for its flags)\n"
           "       safetymap --version\n"
           "local commands (safetymap local <command>): compute in-process from a URDF, no server\n"
        << local_usage() << "remote commands: call a safetymapd server\n"
        << usage_lines(kRemote, 11)
        << "  remote commands take --server HOST:PORT (default 127.0.0.1:50051), --deadline S\n"
           "  and --tls, --tls-ca, --tls-cert, --tls-key, --tls-server-name\n";
  if (!help && !name.empty()) err << "safetymap: unknown command '" << name << "'\n";
  return help ? 0 : 2;
}

}  // namespace safetymap::client
