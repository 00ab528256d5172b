// Built by the install test with nothing but `pkg-config --cflags --libs safetymap-client
// safetymap-core`: the client library's health and robots calls against a server, and the
// core's ISO/TS 15066 table.
#include <cstdio>
#include <exception>

#include "client/library/client.hpp"
#include "core/biomech/iso_ts_15066.hpp"
#include "core/common/version.hpp"

int main(int argc, char** argv) try {
  if (argc != 2) {
    std::fprintf(stderr, "usage: pkg_config_client HOST:PORT\n");
    return 2;
  }
  safetymap::ClientOptions options;
  options.deadline_s = 30;
  safetymap::Client client(argv[1], options);
  const bool serving = client.health() == grpc::health::v1::HealthCheckResponse::SERVING;
  std::printf("version %s\n", safetymap::kVersion);
  std::printf("health %s\n", serving ? "SERVING" : "not serving");
  std::printf("robots %zu\n", client.robots().size());
  std::printf("body regions %zu\n", safetymap::body_regions().size());
  try {
    client.robot("no_such_robot");
  } catch (const safetymap::ClientError& error) {
    std::printf("error %s: %s\n", error.code_name(), error.message().c_str());
  }
  return 0;
} catch (const std::exception& error) {
  std::fprintf(stderr, "pkg_config_client: %s\n", error.what());
  return 1;
}
