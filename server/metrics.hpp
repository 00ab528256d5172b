#pragma once
// safetymapd's Prometheus metrics: per-method call counts by status code and latency
// histograms (relaxed atomic counters, no lock on the call path), the map builds in progress,
// and the text exposition format 0.0.4 with the gauges read at scrape time.
#include <array>
#include <atomic>
#include <chrono>
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <google/protobuf/descriptor.h>
#include <grpcpp/support/status.h>

#include "engine/service.hpp"

namespace safetymap::server {

/// Upper bounds (seconds) of the latency histogram buckets; +Inf follows the last.
inline constexpr std::array<double, 19> kLatencyBucketsS = {
    0.0001, 0.00025, 0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1,
    0.25,   0.5,     1.0,    2.5,   5.0,    10.0,  30.0, 60.0,  300.0};

inline constexpr int kStatusCodes = 17;  // OK .. UNAUTHENTICATED

/// One method's counters; record() is safe from any thread.
class MethodMetrics {
 public:
  void record(grpc::StatusCode code, std::chrono::nanoseconds latency);

  std::uint64_t calls(grpc::StatusCode code) const;
  /// Calls per bucket (not cumulative), the last one is +Inf.
  std::array<std::uint64_t, kLatencyBucketsS.size() + 1> buckets() const;
  double latency_sum_s() const;

 private:
  std::array<std::atomic<std::uint64_t>, kStatusCodes + 1> by_code_{};  // last: unknown codes
  std::array<std::atomic<std::uint64_t>, kLatencyBucketsS.size() + 1> buckets_{};
  std::atomic<std::uint64_t> latency_sum_ns_{0};
};

/// The map builds running now, with their progress.
class BuildTracker {
 public:
  struct Build {
    std::int64_t id;
    std::string robot;  // as the request named it
    double fraction;
  };

  std::int64_t start(std::string robot);
  void progress(std::int64_t id, double fraction);
  void finish(std::int64_t id);
  std::vector<Build> running() const;

 private:
  mutable std::mutex mutex_;
  std::int64_t next_id_ = 1;
  std::map<std::int64_t, Build> builds_;
};

/// What a scrape reads besides the counters.
struct ScrapeInputs {
  std::optional<engine::CacheStats> cache;  // unset before the engine is open
  std::size_t cache_capacity_bytes = 0;
  int calls_in_flight = 0;
  std::size_t memory_reserved_bytes = 0;  // every call's admission reservations
  std::size_t memory_budget_bytes = 0;    // their limit
  std::size_t unsent_replies = 0;         // finished calls whose reply the client has not taken
  struct PoolLoad {
    const char* pool;
    std::size_t running, queued;
  };
  std::vector<PoolLoad> pools;  // each worker pool's running and queued calls
  std::string db_path;          // its size and its -wal file's; ":memory:" has none
};

/// Counters for every method of a service, in the descriptor's order: safetymap.v1.SafetyMap
/// by default (grpc.health.v1 is served by gRPC and not counted).
class Metrics {
 public:
  Metrics();
  explicit Metrics(const google::protobuf::ServiceDescriptor& service);

  /// The counters of one of the service's methods.
  MethodMetrics& method(const google::protobuf::MethodDescriptor& method);
  BuildTracker& builds() { return builds_; }

  /// The Prometheus text exposition of everything.
  std::string render(const ScrapeInputs& inputs) const;

 private:
  const google::protobuf::ServiceDescriptor& service_;
  std::unique_ptr<MethodMetrics[]> methods_;  // one per method of service_, by its index
  BuildTracker builds_;
  double start_time_s_;  // Unix time of construction
};

}  // namespace safetymap::server
