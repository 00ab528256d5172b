// safetymap: the Safety Map command-line client.
//   safetymap local ...    compute in-process from a URDF (no server)
//   safetymap <command>    call a safetymapd server (cli/remote_commands.cpp)
#include <iostream>
#include <string>

#include "core/common/cpu.hpp"
#include "core/common/version.hpp"

#include "cli/local_commands.hpp"
#include "cli/remote_commands.hpp"

int main(int argc, char** argv) {
  if (const std::string cpu = safetymap::unsupported_cpu_message("safetymap"); !cpu.empty()) {
    std::cerr << cpu << "\n";
    return 2;
  }
  const std::string group = argc > 1 ? argv[1] : "";
  if (group == "--version") {
    std::cout << "safetymap " << safetymap::kVersion << "\n";
    return 0;
  }
  if (group == "local") return safetymap::client::run_local(argc, argv, 2, std::cout, std::cerr);
  // A database-to-database copy: no server, so the local command.
  if (group == "migrate") return safetymap::client::run_local(argc, argv, 1, std::cout, std::cerr);
  if (safetymap::client::is_remote_command(group)) {
    return safetymap::client::run_remote(group, argc, argv, 2, std::cout, std::cerr);
  }
  const bool help = group == "--help" || group == "help";
  std::ostream& usage = help ? std::cout : std::cerr;
  usage << "usage: safetymap <command> [flags]   (safetymap <command> --help for its flags)\n"
           "       safetymap --version\n"
           "local commands (safetymap local <command>): compute in-process from a URDF, no server\n"
        << safetymap::client::local_usage() << "remote commands: call a safetymapd server\n"
        << safetymap::client::remote_usage()
        << "  remote commands take --server HOST:PORT (default 127.0.0.1:50051), --deadline S\n"
           "  and --tls, --tls-ca, --tls-cert, --tls-key, --tls-server-name\n";
  if (!help && !group.empty()) std::cerr << "safetymap: unknown command '" << group << "'\n";
  return help ? 0 : 2;
}
