// safetymapd: the Safety Map gRPC server. See docs/api.md and `safetymapd --help`.
#include "server/daemon.hpp"

int main(int argc, char** argv) {
  return safetymap::server::daemon_main(argc, argv);
}
