// safetymapd: the Safety Map gRPC server. See docs/api.md and `safetymapd --help`.
#include <iostream>
#include <string>

#include "core/common/cpu.hpp"
#include "core/common/version.hpp"

#include "rpc/grpc_runtime.hpp"
#include "server/config.hpp"
#include "server/daemon.hpp"
#include "server/logging.hpp"

int main(int argc, char** argv) {
  if (const std::string cpu = safetymap::unsupported_cpu_message("safetymapd"); !cpu.empty()) {
    std::cerr << cpu << "\n";
    return 2;
  }
  using namespace safetymap::server;
  for (int i = 1; i < argc; ++i) {
    if (std::string(argv[i]) == "--version") {
      std::cout << "safetymapd " << safetymap::kVersion << "\n";
      return 0;
    }
  }
  safetymap::rpc::configure_grpc_runtime();
  ServerConfig config;
  bool help = false;
  try {
    config = parse_config(argc, argv, help);
    if (help) {
      std::cout << config_usage() << "  --version\n      print the version and exit\n";
      return 0;
    }
    setup_logging(config.log_level,
                  config.log_format == "json" ? LogFormat::kJson : LogFormat::kText);
  } catch (const std::exception& e) {
    std::cerr << "safetymapd: " << e.what() << "\n";
    return 2;
  }
  return run_daemon(config);
}
