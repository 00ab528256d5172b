#pragma once
// CPU seconds used so far by this process (getrusage) and by the server: from the
// process_cpu_seconds_total line of its metrics endpoint, or from /proc/PID/stat.
#include <optional>
#include <string>

namespace safetymap::load {

/// User plus system CPU seconds of this process.
double client_cpu_s();

/// The server's CPU seconds, from whichever source was given.
class ServerCpu {
 public:
  /// metrics: host:port of the server's --metrics-listen; pid: a local server. Neither: none.
  ServerCpu(std::string metrics, std::optional<int> pid)
      : metrics_(std::move(metrics)), pid_(pid) {}

  bool available() const { return !metrics_.empty() || pid_.has_value(); }
  /// The reading, or nullopt with `error` set.
  std::optional<double> read(std::string& error) const;

 private:
  std::string metrics_;
  std::optional<int> pid_;
};

/// GET http://host:port/metrics; the body, or nullopt with `error` set.
std::optional<std::string> fetch_metrics(const std::string& host_port, std::string& error);

/// The value of an unlabelled sample `name` in a Prometheus text exposition.
std::optional<double> metric_value(const std::string& text, const std::string& name);

}  // namespace safetymap::load
