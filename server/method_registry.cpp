#include "server/method_registry.hpp"

#include <array>
#include <stdexcept>
#include <string>

namespace safetymap::server {
namespace {

using enum RunOn;
using enum Streaming;

// One row per method of safetymap.v1.SafetyMap, in the descriptor's order. A reply bound is a
// function of server/reply_size.hpp (checked before computing), or what else the reply holds.
constexpr std::array kRows = std::to_array<MethodRow>({
    {"RegisterRobot", Role::kAdmin, kPool, 0, kUnary, "a robot record", "Handlers::register_robot"},
    {"ListRobots", Role::kReader, kPool, 0, kUnary, "none: every stored robot's record",
     "Handlers::list_robots"},
    {"GetRobot", Role::kReader, kPool, 0, kUnary, "check_reply, once built", "Handlers::get_robot"},
    {"DeleteRobot", Role::kAdmin, kPool, 0, kUnary, "two numbers", "Handlers::delete_robot"},
    {"BuildMap", Role::kAdmin, kHeavyPool, 0, kServerStream, "progress messages, then a map record",
     "Handlers::build_map"},
    {"GetMap", Role::kReader, kHeavyPool, 0, kUnary, "get_map_reply_size", "Handlers::get_map"},
    {"ListMaps", Role::kReader, kPool, 0, kUnary, "none: every stored map's record",
     "Handlers::list_maps"},
    {"ExportSamples", Role::kReader, kPool, 0, kServerStream,
     "one block at a time (samples_per_block, --max-message-bytes)",
     "Handlers::open_sample_export"},
    {"UpdatePayload", Role::kReader, kHeavyPool, 0, kUnary, "update_payload_reply_size",
     "Handlers::update_payload"},
    {"QueryPoint", Role::kReader, kPool, kInlineBatch, kUnary, "query_point_reply_size",
     "Handlers::query_point"},
    {"CheckTrajectory", Role::kReader, kHeavyPool, 0, kUnary, "check_trajectory_reply_size",
     "Handlers::check_trajectory"},
    {"StreamSpeedLimit", Role::kReader, kPool, 0, kBidi,
     "one reply per message (SpeedLimitSession)", "SpeedLimitSession::answer"},
    {"ListBodyRegions", Role::kReader, kInline, 0, kUnary, "none: core's table of twelve regions",
     "Handlers::list_body_regions"},
});

Streaming streaming_of(const google::protobuf::MethodDescriptor& method) {
  if (method.client_streaming()) return kBidi;  // the service has no client-only stream
  return method.server_streaming() ? kServerStream : kUnary;
}

}  // namespace

std::span<const MethodRow> method_rows() {
  return kRows;
}

const MethodRow* find_method_row(std::string_view method) {
  for (const MethodRow& row : kRows) {
    if (row.name == method) return &row;
  }
  return nullptr;
}

const MethodRow& method_row(std::string_view method) {
  const MethodRow* row = find_method_row(method);
  if (!row) {
    throw std::logic_error("the method registry (server/method_registry.cpp) has no row for " +
                           std::string(method));
  }
  return *row;
}

RunOn run_on_for(const MethodRow& row, std::size_t batch, bool nothing_waits) {
  return row.inline_batch > 0 && batch <= row.inline_batch && nothing_waits ? kInline : row.run_on;
}

const char* streaming_name(Streaming streaming) {
  switch (streaming) {
    case kUnary:
      return "unary";
    case kServerStream:
      return "a server stream";
    case kBidi:
      return "a bidirectional stream";
  }
  return "?";
}

void check_method_registry(const google::protobuf::ServiceDescriptor& service) {
  std::string problems;
  const auto add = [&problems](const std::string& problem) {
    problems += (problems.empty() ? "" : "; ") + problem;
  };
  for (int i = 0; i < service.method_count(); ++i) {
    const google::protobuf::MethodDescriptor& method = *service.method(i);
    const MethodRow* row = find_method_row(method.name());
    if (!row) {
      add(method.full_name() + " has no row in the method registry (server/method_registry.cpp)");
    } else if (row->streaming != streaming_of(method)) {
      add("the method registry (server/method_registry.cpp) has " + method.name() + " as " +
          streaming_name(row->streaming) + ", but " + method.full_name() + " is " +
          streaming_name(streaming_of(method)));
    }
  }
  for (const MethodRow& row : kRows) {
    if (service.FindMethodByName(std::string(row.name)) == nullptr) {
      add("the method registry (server/method_registry.cpp) has a row for " +
          std::string(row.name) + ", which " + service.full_name() + " does not have");
    }
  }
  if (!problems.empty()) throw std::logic_error(problems);
}

}  // namespace safetymap::server
