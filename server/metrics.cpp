#include "server/metrics.hpp"

#include <sys/resource.h>
#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <stdexcept>

#include "rpc/methods.hpp"
#include "rpc/status_name.hpp"

namespace safetymap::server {
namespace {

std::string number(double v) {
  char buffer[32];
  std::snprintf(buffer, sizeof(buffer), "%.17g", v);
  return buffer;
}

std::string bound(double v) {
  char buffer[32];
  std::snprintf(buffer, sizeof(buffer), "%g", v);
  return buffer;
}

// A label value with \, " and newline escaped.
std::string label(std::string_view value) {
  std::string out;
  for (const char c : value) {
    if (c == '\\' || c == '"') {
      out += '\\';
      out += c;
    } else if (c == '\n') {
      out += "\\n";
    } else {
      out += c;
    }
  }
  return out;
}

void header(std::string& out, const char* name, const char* type, const char* help) {
  out += std::string("# HELP ") + name + " " + help + "\n# TYPE " + name + " " + type + "\n";
}

void sample(std::string& out, const std::string& name, const std::string& labels,
            const std::string& value) {
  out += name;
  if (!labels.empty()) out += "{" + labels + "}";
  out += " " + value + "\n";
}

double process_cpu_s() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  auto seconds = [](const timeval& t) {
    return static_cast<double>(t.tv_sec) + 1e-6 * static_cast<double>(t.tv_usec);
  };
  return seconds(usage.ru_utime) + seconds(usage.ru_stime);
}

std::optional<double> resident_bytes() {
  std::ifstream statm("/proc/self/statm");
  std::uint64_t size = 0, resident = 0;
  if (!(statm >> size >> resident)) return std::nullopt;
  return static_cast<double>(resident) * static_cast<double>(sysconf(_SC_PAGESIZE));
}

std::uint64_t file_bytes(const std::string& path) {
  std::error_code error;
  const auto size = std::filesystem::file_size(path, error);
  return error ? 0 : size;
}

double unix_now_s() {
  return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
}

}  // namespace

void MethodMetrics::record(grpc::StatusCode code, std::chrono::nanoseconds latency) {
  const int c = static_cast<int>(code);
  by_code_[c >= 0 && c < kStatusCodes ? c : kStatusCodes].fetch_add(1, std::memory_order_relaxed);
  const double s = std::chrono::duration<double>(latency).count();
  const auto it = std::lower_bound(kLatencyBucketsS.begin(), kLatencyBucketsS.end(), s);
  buckets_[static_cast<std::size_t>(it - kLatencyBucketsS.begin())].fetch_add(
      1, std::memory_order_relaxed);
  latency_sum_ns_.fetch_add(static_cast<std::uint64_t>(std::max<std::int64_t>(0, latency.count())),
                            std::memory_order_relaxed);
}

std::uint64_t MethodMetrics::calls(grpc::StatusCode code) const {
  const int c = static_cast<int>(code);
  return by_code_[c >= 0 && c < kStatusCodes ? c : kStatusCodes].load(std::memory_order_relaxed);
}

std::array<std::uint64_t, kLatencyBucketsS.size() + 1> MethodMetrics::buckets() const {
  std::array<std::uint64_t, kLatencyBucketsS.size() + 1> out{};
  for (std::size_t i = 0; i < out.size(); ++i) out[i] = buckets_[i].load(std::memory_order_relaxed);
  return out;
}

double MethodMetrics::latency_sum_s() const {
  return 1e-9 * static_cast<double>(latency_sum_ns_.load(std::memory_order_relaxed));
}

std::int64_t BuildTracker::start(std::string robot) {
  std::lock_guard lock(mutex_);
  const std::int64_t id = next_id_++;
  builds_.emplace(id, Build{id, std::move(robot), 0.0});
  return id;
}

void BuildTracker::progress(std::int64_t id, double fraction) {
  std::lock_guard lock(mutex_);
  if (const auto it = builds_.find(id); it != builds_.end()) it->second.fraction = fraction;
}

void BuildTracker::finish(std::int64_t id) {
  std::lock_guard lock(mutex_);
  builds_.erase(id);
}

std::vector<BuildTracker::Build> BuildTracker::running() const {
  std::lock_guard lock(mutex_);
  std::vector<Build> out;
  for (const auto& [id, build] : builds_) out.push_back(build);
  return out;
}

Metrics::Metrics() : Metrics(rpc::service_descriptor()) {}

Metrics::Metrics(const google::protobuf::ServiceDescriptor& service)
    : service_(service),
      methods_(std::make_unique<MethodMetrics[]>(static_cast<std::size_t>(service.method_count()))),
      start_time_s_(unix_now_s()) {}

MethodMetrics& Metrics::method(const google::protobuf::MethodDescriptor& method) {
  if (method.service() != &service_) {
    throw std::logic_error("metrics: " + method.full_name() + " is not a method of " +
                           service_.full_name());
  }
  return methods_[static_cast<std::size_t>(method.index())];
}

std::string Metrics::render(const ScrapeInputs& in) const {
  std::string out;
  out.reserve(16 << 10);

  header(out, "safetymap_calls_total", "counter",
         "Calls of safetymap.v1.SafetyMap finished, by method and status code.");
  const auto method_count = static_cast<std::size_t>(service_.method_count());
  for (std::size_t m = 0; m < method_count; ++m) {
    const std::string& method = service_.method(static_cast<int>(m))->name();
    for (int c = 0; c <= kStatusCodes; ++c) {
      const auto code = static_cast<grpc::StatusCode>(c);
      const std::uint64_t n = methods_[m].calls(code);
      if (n == 0 && c != 0) continue;  // OK always, other codes once seen
      const char* name = c < kStatusCodes ? rpc::status_code_name(code) : "UNKNOWN";
      sample(out, "safetymap_calls_total", "method=\"" + method + "\",code=\"" + name + "\"",
             std::to_string(n));
    }
  }

  header(out, "safetymap_call_duration_seconds", "histogram",
         "Time from a call's arrival to its status, by method.");
  for (std::size_t m = 0; m < method_count; ++m) {
    const std::string method = "method=\"" + service_.method(static_cast<int>(m))->name() + "\"";
    const auto buckets = methods_[m].buckets();
    std::uint64_t cumulative = 0;
    for (std::size_t b = 0; b < buckets.size(); ++b) {
      cumulative += buckets[b];
      const std::string le = b < kLatencyBucketsS.size() ? bound(kLatencyBucketsS[b]) : "+Inf";
      sample(out, "safetymap_call_duration_seconds_bucket", method + ",le=\"" + le + "\"",
             std::to_string(cumulative));
    }
    sample(out, "safetymap_call_duration_seconds_sum", method, number(methods_[m].latency_sum_s()));
    sample(out, "safetymap_call_duration_seconds_count", method, std::to_string(cumulative));
  }

  header(out, "safetymap_calls_in_flight", "gauge", "Calls admitted and not finished yet.");
  sample(out, "safetymap_calls_in_flight", "", std::to_string(in.calls_in_flight));
  header(out, "safetymap_memory_reserved_bytes", "gauge",
         "Memory the calls have reserved: requests, scratch space and unsent replies.");
  sample(out, "safetymap_memory_reserved_bytes", "", std::to_string(in.memory_reserved_bytes));
  header(out, "safetymap_memory_budget_bytes", "gauge",
         "The calls' memory budget (--max-memory less the map cache).");
  sample(out, "safetymap_memory_budget_bytes", "", std::to_string(in.memory_budget_bytes));
  header(out, "safetymap_unsent_replies", "gauge",
         "Finished calls whose reply the client has not taken yet.");
  sample(out, "safetymap_unsent_replies", "", std::to_string(in.unsent_replies));
  header(
      out, "safetymap_pool_running_calls", "gauge",
      "Calls running on a worker pool (blocking: database calls, heavy: builds and whole maps).");
  for (const ScrapeInputs::PoolLoad& p : in.pools) {
    sample(out, "safetymap_pool_running_calls", std::string("pool=\"") + p.pool + "\"",
           std::to_string(p.running));
  }
  header(out, "safetymap_pool_queued_calls", "gauge", "Calls waiting for a worker of a pool.");
  for (const ScrapeInputs::PoolLoad& p : in.pools) {
    sample(out, "safetymap_pool_queued_calls", std::string("pool=\"") + p.pool + "\"",
           std::to_string(p.queued));
  }

  if (in.cache) {
    header(out, "safetymap_map_cache_hits_total", "counter", "Map lookups answered from memory.");
    sample(out, "safetymap_map_cache_hits_total", "", std::to_string(in.cache->hits));
    header(out, "safetymap_map_cache_misses_total", "counter",
           "Map lookups that read the database.");
    sample(out, "safetymap_map_cache_misses_total", "", std::to_string(in.cache->misses));
    header(out, "safetymap_map_cache_bytes", "gauge",
           "Approximate bytes of the decoded maps held in memory.");
    sample(out, "safetymap_map_cache_bytes", "", std::to_string(in.cache->bytes));
    header(out, "safetymap_map_cache_entries", "gauge", "Maps held in memory.");
    sample(out, "safetymap_map_cache_entries", "", std::to_string(in.cache->entries));
    header(out, "safetymap_map_cache_capacity_bytes", "gauge",
           "The cache's limit (--map-cache-bytes).");
    sample(out, "safetymap_map_cache_capacity_bytes", "", std::to_string(in.cache_capacity_bytes));
    header(out, "safetymap_robot_store_reads_total", "counter",
           "Robots read from the database because they were not cached.");
    sample(out, "safetymap_robot_store_reads_total", "",
           std::to_string(in.cache->robot_store_reads));
    header(out, "safetymap_map_samples_decoded_total", "counter",
           "Maps whose samples were read from the database and decoded.");
    sample(out, "safetymap_map_samples_decoded_total", "",
           std::to_string(in.cache->map_samples_decoded));
    header(out, "safetymap_map_figures_reads_total", "counter",
           "Maps whose per-cuboid figures alone were read from the database (for views).");
    sample(out, "safetymap_map_figures_reads_total", "",
           std::to_string(in.cache->map_figures_reads));
  }

  const std::vector<BuildTracker::Build> builds = builds_.running();
  header(out, "safetymap_map_builds_in_progress", "gauge", "Map builds running now.");
  sample(out, "safetymap_map_builds_in_progress", "", std::to_string(builds.size()));
  header(out, "safetymap_map_build_progress_ratio", "gauge",
         "Fraction done of each running map build.");
  for (const BuildTracker::Build& b : builds) {
    sample(out, "safetymap_map_build_progress_ratio",
           "build=\"" + std::to_string(b.id) + "\",robot=\"" + label(b.robot) + "\"",
           number(b.fraction));
  }

  if (in.db_path != ":memory:" && !in.db_path.empty()) {
    header(out, "safetymap_database_bytes", "gauge",
           "Size of the SQLite database file and of its write-ahead log.");
    sample(out, "safetymap_database_bytes", "file=\"db\"", std::to_string(file_bytes(in.db_path)));
    sample(out, "safetymap_database_bytes", "file=\"wal\"",
           std::to_string(file_bytes(in.db_path + "-wal")));
  }

  header(out, "process_cpu_seconds_total", "counter", "User and system CPU time of safetymapd.");
  sample(out, "process_cpu_seconds_total", "", number(process_cpu_s()));
  if (const auto rss = resident_bytes()) {
    header(out, "process_resident_memory_bytes", "gauge", "Resident memory of safetymapd.");
    sample(out, "process_resident_memory_bytes", "", number(*rss));
  }
  header(out, "process_start_time_seconds", "gauge", "Start time of safetymapd (Unix seconds).");
  sample(out, "process_start_time_seconds", "", number(start_time_s_));
  return out;
}

}  // namespace safetymap::server
