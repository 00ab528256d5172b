#include "server/call_gate.hpp"

#include <string>

namespace safetymap::server {

std::optional<std::chrono::steady_clock::time_point> database_deadline(
    std::chrono::system_clock::time_point call_deadline) {
  if (call_deadline == std::chrono::system_clock::time_point::max()) return std::nullopt;
  const auto left = call_deadline - std::chrono::system_clock::now() - kReplyMargin;
  return std::chrono::steady_clock::now() +
         std::chrono::duration_cast<std::chrono::steady_clock::duration>(left);
}

WorkerPool& pool_for(ServerState& state, RunOn where) {
  return where == RunOn::kHeavyPool ? state.heavy_pool : state.pool;
}

grpc::Status shutting_down_status() {
  return {grpc::StatusCode::UNAVAILABLE, "safetymapd is shutting down; retry elsewhere or later"};
}

grpc::Status refused_status(const WorkerPool& pool, WorkerPool::Submitted why) {
  switch (why) {
    case WorkerPool::Submitted::kFull:
      return {grpc::StatusCode::RESOURCE_EXHAUSTED,
              "server busy: " + std::to_string(pool.options().max_queue) +
                  " calls are already waiting for a worker (--max-queue); retry later"};
    case WorkerPool::Submitted::kCallerFull:
      return {grpc::StatusCode::RESOURCE_EXHAUSTED,
              "this caller has " + std::to_string(pool.options().max_queue_per_caller) +
                  " calls waiting for a worker already (--max-queue-per-caller); retry when one "
                  "has finished"};
    case WorkerPool::Submitted::kStopping:
    case WorkerPool::Submitted::kQueued:
      break;
  }
  return shutting_down_status();
}

}  // namespace safetymap::server
