// safetymap: the Safety Map command-line client.
//   safetymap local ...    compute in-process from a URDF (no server)
//   safetymap <command>    call a safetymapd server
// Every command is one row of the command table (cli/commands.cpp).
#include <iostream>
#include <string>

#include "cli/commands.hpp"
#include "core/common/cpu.hpp"
#include "core/common/version.hpp"

int main(int argc, char** argv) {
  if (const std::string cpu = safetymap::unsupported_cpu_message("safetymap"); !cpu.empty()) {
    std::cerr << cpu << "\n";
    return 2;
  }
  if (argc > 1 && std::string(argv[1]) == "--version") {
    std::cout << "safetymap " << safetymap::kVersion << "\n";
    return 0;
  }
  return safetymap::client::run_cli(argc, argv, std::cout, std::cerr);
}
