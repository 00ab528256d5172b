// libFuzzer target for every request message of safetymap.v1: the first byte picks the message,
// the rest is parsed as that protobuf and handled by server::Handlers over an in-memory store
// with the shipped PUMA 560 registered (and, for reads, one tiny map built). Every exception is
// mapped to a status as the gRPC layer does; INTERNAL (or UNKNOWN) is a finding, as is any crash
// or sanitizer report.
#include <atomic>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <string>

#include <google/protobuf/stubs/logging.h>

#include "engine/robot_source.hpp"
#include "engine/service.hpp"
#include "server/handlers.hpp"
#include "server/speed_limit_session.hpp"
#include "server/status.hpp"
#include "storage/sqlite/sqlite_store.hpp"

namespace {

namespace pb = ::safetymap::v1;
using safetymap::server::Admission;
using safetymap::server::Handlers;

// The server's default budget for calls; each call holds a ticket as in safetymapd.
Admission& admission() {
  static Admission instance{safetymap::server::AdmissionLimits{}};
  return instance;
}

// Small limits keep every map build to a few milliseconds.
safetymap::engine::ServiceLimits service_limits() {
  safetymap::engine::ServiceLimits limits;
  limits.map.max_samples = 64;
  limits.map.max_directions = 8;
  limits.max_urdf_bytes = 64 << 10;
  limits.map_cache_bytes = 1 << 20;
  return limits;
}

safetymap::server::RequestLimits request_limits() {
  safetymap::server::RequestLimits limits;
  limits.max_batch = 8;
  limits.max_points = 4;
  limits.max_regions = 4;
  limits.build_threads = 1;
  limits.payload_threads = 1;
  return limits;
}

// One store, engine and handler set; `with_map` also builds map 1 of puma560 (16 samples).
struct Context {
  explicit Context(bool with_map)
      : store(":memory:"), service(store, service_limits()), handlers(service, request_limits()) {
    safetymap::engine::RobotSpec spec;
    spec.name = "puma560";
    spec.urdf = read_shipped("puma560");
    service.register_robot(spec);
    if (with_map) {
      pb::BuildMapRequest request;
      request.set_robot("puma560");
      request.mutable_params()->set_samples(16);
      pb::BuildResult result;
      const std::atomic<bool> cancel{false};
      Admission::Ticket ticket;
      admission().open(ticket, "fuzz");
      handlers.build_map(
          request, [](safetymap::BuildPhase, double) {}, cancel, result, ticket);
    }
  }

  static std::string read_shipped(const std::string& name) {
    std::FILE* file = std::fopen(safetymap::engine::shipped_robot_path(name).c_str(), "rb");
    if (!file) std::abort();
    std::string text;
    char buffer[4096];
    for (std::size_t n; (n = std::fread(buffer, 1, sizeof buffer, file)) > 0;)
      text.append(buffer, n);
    std::fclose(file);
    return text;
  }

  safetymap::storage::SqliteStore store;
  safetymap::engine::Service service;
  Handlers handlers;
};

// Reads share one context; requests that write get a fresh one, so every input replays alike.
Context& read_context() {
  static Context context(true);
  return context;
}

template <typename Request>
bool parse(const std::uint8_t* data, std::size_t size, Request& request) {
  return request.ParseFromArray(data, static_cast<int>(size));
}

constexpr int kMessages = 11;

void handle(std::uint8_t selector, const std::uint8_t* data, std::size_t size) {
  const std::atomic<bool> cancel{false};
  Admission::Ticket ticket;
  admission().open(ticket, "fuzz");
  switch (selector % kMessages) {
    case 0: {
      pb::RegisterRobotRequest request;
      pb::RegisterRobotResponse response;
      if (!parse(data, size, request)) return;
      Context fresh(false);
      fresh.handlers.register_robot(request, response, ticket);
      return;
    }
    case 1: {
      pb::ListRobotsRequest request;
      pb::ListRobotsResponse response;
      if (parse(data, size, request)) read_context().handlers.list_robots(request, response);
      return;
    }
    case 2: {
      pb::GetRobotRequest request;
      pb::GetRobotResponse response;
      if (parse(data, size, request)) read_context().handlers.get_robot(request, response);
      return;
    }
    case 3: {
      pb::DeleteRobotRequest request;
      pb::DeleteRobotResponse response;
      if (!parse(data, size, request)) return;
      Context fresh(false);
      fresh.handlers.delete_robot(request, response);
      return;
    }
    case 4: {
      pb::BuildMapRequest request;
      pb::BuildResult result;
      if (!parse(data, size, request)) return;
      Context fresh(false);
      fresh.handlers.build_map(
          request, [](safetymap::BuildPhase, double) {}, cancel, result, ticket);
      return;
    }
    case 5: {
      pb::GetMapRequest request;
      pb::GetMapResponse response;
      if (parse(data, size, request))
        read_context().handlers.get_map(request, response, cancel, ticket);
      return;
    }
    case 6: {
      pb::ListMapsRequest request;
      pb::ListMapsResponse response;
      if (parse(data, size, request)) read_context().handlers.list_maps(request, response);
      return;
    }
    case 7: {
      pb::UpdatePayloadRequest request;
      pb::UpdatePayloadResponse response;
      if (parse(data, size, request))
        read_context().handlers.update_payload(request, response, cancel, ticket);
      return;
    }
    case 8: {
      pb::QueryPointRequest request;
      pb::QueryPointResponse response;
      if (parse(data, size, request))
        read_context().handlers.query_point(request, response, cancel, ticket);
      return;
    }
    case 9: {
      pb::CheckTrajectoryRequest request;
      pb::CheckTrajectoryResponse response;
      if (parse(data, size, request))
        read_context().handlers.check_trajectory(request, response, cancel, ticket);
      return;
    }
    case 10: {
      // A stream of two messages: this one, then the same state without its setup.
      pb::SpeedLimitRequest request;
      pb::SpeedLimitResponse response;
      if (!parse(data, size, request)) return;
      safetymap::server::SpeedLimitSession session;
      session.answer(read_context().handlers, request, response);
      request.clear_setup();
      session.answer(read_context().handlers, request, response);
      return;
    }
  }
}

}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  // protobuf logs every string field with invalid UTF-8 it refuses to parse.
  google::protobuf::SetLogHandler(nullptr);
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size == 0) return 0;
  try {
    handle(data[0], data + 1, size - 1);
  } catch (...) {
    const grpc::Status status = safetymap::server::status_from_current_exception();
    if (status.error_code() == grpc::StatusCode::INTERNAL ||
        status.error_code() == grpc::StatusCode::UNKNOWN) {
      std::fprintf(stderr, "request_fuzzer: message %d answered %d: %s\n", data[0] % kMessages,
                   static_cast<int>(status.error_code()), status.error_message().c_str());
      std::abort();
    }
  }
  return 0;
}
