#pragma once
// Drives the calls: a closed loop (connections x calls in flight, each call started when the
// one before it ends) or an open loop (Poisson arrivals at a rate; a call's latency counts
// from its scheduled time, so a slow server shows as latency, not as fewer calls). Warm-up
// calls are made and not counted; the measured phase ends after a duration or a call count.
// The speed-limit workload runs one stream per connection instead (speed_limit_stream.hpp);
// there a call is one message and its reply, timed from its intended send time, and a stream
// that ends with an error counts as one failed call with its status.
#include <array>
#include <atomic>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <ostream>
#include <string>
#include <vector>

#include "load/cpu_usage.hpp"
#include "load/latency_histogram.hpp"
#include "load/workloads.hpp"

namespace safetymap::load {

inline constexpr int kStatusCodes = 17;  // OK .. UNAUTHENTICATED

struct KindResult {
  Kind kind;
  std::uint64_t calls = 0;
  std::map<std::string, std::uint64_t> status;  // code name -> calls
  std::unique_ptr<LatencyHistogram> latency = std::make_unique<LatencyHistogram>();
};

struct RunResult {
  double measured_s = 0;          // measure start to the last measured call's end
  std::vector<KindResult> kinds;  // in the order of the mix
  std::unique_ptr<LatencyHistogram> latency = std::make_unique<LatencyHistogram>();  // all kinds
  // speed-limit at a fixed rate: how late each measured message was sent after its scheduled
  // time, and its round trip from then to its reply (the two make up its latency)
  std::unique_ptr<LatencyHistogram> send_delay, round_trip;
  std::uint64_t calls = 0;
  std::uint64_t errors = 0;
  std::map<std::string, std::uint64_t> status;
  std::map<std::string, std::string> first_error;  // code name -> the first message seen
  double client_cpu_s = 0;
  std::optional<double> server_cpu_s;
  std::string server_cpu_error;  // why server_cpu_s is missing, when a source was given
};

class LoadRunner {
 public:
  LoadRunner(const LoadOptions& options, Workloads& workloads);

  /// Runs warm-up and measurement; progress lines go to `progress` once a second.
  RunResult run(std::ostream* progress);

 private:
  struct KindCounters {
    std::array<std::atomic<std::uint64_t>, kStatusCodes + 1> by_code{};
    LatencyHistogram latency;
  };

  Kind next_kind();
  // Whether a call intended at `intended` is made; false once the call count bound is reached.
  bool admit(Clock::time_point intended);
  // Starts a call intended at `intended`; false once the call count bound is reached.
  bool issue(int connection, Clock::time_point intended);
  void complete(Call* call, const grpc::Status& status);
  // Counts a call's end (its latency from `intended`, when given, if it is measured).
  void record(Kind kind, std::optional<Clock::time_point> intended, Clock::time_point now,
              grpc::StatusCode code, const std::string& message);
  void run_streams();
  void closed_loop_next(int connection);
  void run_open_loop();
  void monitor(std::ostream* progress);
  bool past_end(Clock::time_point t) const;

  const LoadOptions& options_;
  Workloads& workloads_;
  std::vector<Kind> sequence_;  // the mix, shuffled, used in turn
  std::atomic<std::uint64_t> next_kind_{0};
  std::vector<std::unique_ptr<KindCounters>> counters_;  // by mix index
  std::array<int, std::size(kKinds)> mix_index_{};       // Kind -> index into counters_
  std::string id_prefix_;
  std::atomic<std::uint64_t> next_id_{0};

  Clock::time_point start_, measure_start_;
  std::optional<Clock::time_point> measure_end_;
  std::atomic<std::int64_t> measured_issued_{0};
  std::atomic<std::int64_t> outstanding_{0};
  std::atomic<std::uint64_t> completed_{0}, failed_{0};  // every phase, for progress lines
  std::atomic<std::int64_t> last_measured_end_ns_{0};    // since measure_start_
  std::atomic<bool> stopping_{false};                    // no new calls
  std::atomic<bool> finished_{false};                    // everything done

  LatencyHistogram send_delay_, round_trip_;  // speed-limit at a fixed rate
  std::mutex errors_mutex_;
  std::map<std::string, std::string> first_error_;

  ServerCpu server_cpu_;
  double client_cpu_start_ = 0;
  std::optional<double> server_cpu_start_;
  std::string server_cpu_error_;
  std::atomic<bool> sampled_start_{false};
};

}  // namespace safetymap::load
