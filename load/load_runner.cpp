#include "load/load_runner.hpp"

#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <random>
#include <thread>

#include "rpc/status_name.hpp"

namespace safetymap::load {
namespace {

std::int64_t ns_between(Clock::time_point from, Clock::time_point to) {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(to - from).count();
}

Clock::duration seconds(double s) {
  return std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(s));
}

int code_index(grpc::StatusCode code) {
  const int c = static_cast<int>(code);
  return c >= 0 && c < kStatusCodes ? c : kStatusCodes;
}

const char* code_name(int index) {
  return index < kStatusCodes ? rpc::status_code_name(static_cast<grpc::StatusCode>(index))
                              : "UNKNOWN";
}

}  // namespace

LoadRunner::LoadRunner(const LoadOptions& options, Workloads& workloads)
    : options_(options), workloads_(workloads), server_cpu_(options.metrics, options.server_pid) {
  int total = 0;
  for (std::size_t i = 0; i < options.mix.size(); ++i) {
    mix_index_[static_cast<std::size_t>(options.mix[i].kind)] = static_cast<int>(i);
    counters_.push_back(std::make_unique<KindCounters>());
    total += options.mix[i].weight;
  }
  const int copies = std::max(1, (100 + total - 1) / total);  // at least 100 entries
  for (int c = 0; c < copies; ++c) {
    for (const WeightedKind& w : options.mix)
      sequence_.insert(sequence_.end(), static_cast<std::size_t>(w.weight), w.kind);
  }
  std::mt19937_64 random(options.seed);
  std::shuffle(sequence_.begin(), sequence_.end(), random);
  char prefix[32];
  std::snprintf(prefix, sizeof(prefix), "load-%d-%08llx-", static_cast<int>(getpid()),
                static_cast<unsigned long long>(std::random_device{}()));
  id_prefix_ = prefix;
}

Kind LoadRunner::next_kind() {
  return sequence_[next_kind_.fetch_add(1, std::memory_order_relaxed) % sequence_.size()];
}

bool LoadRunner::past_end(Clock::time_point t) const {
  return measure_end_ && t >= *measure_end_;
}

bool LoadRunner::admit(Clock::time_point intended) {
  if (stopping_) return false;
  if (intended >= measure_start_ && options_.calls &&
      measured_issued_.fetch_add(1, std::memory_order_relaxed) >= *options_.calls) {
    stopping_ = true;
    return false;
  }
  return true;
}

bool LoadRunner::issue(int connection, Clock::time_point intended) {
  if (!admit(intended)) return false;
  auto* call = new Call;
  call->kind = next_kind();
  call->connection = connection;
  call->intended = intended;
  call->context.set_deadline(std::chrono::system_clock::now() + seconds(options_.deadline_s));
  call->context.AddMetadata("x-request-id", id_prefix_ + std::to_string(next_id_.fetch_add(
                                                             1, std::memory_order_relaxed)));
  outstanding_.fetch_add(1);
  workloads_.start(*call, [this, call](grpc::Status status) { complete(call, status); });
  return true;
}

void LoadRunner::record(Kind kind, std::optional<Clock::time_point> intended, Clock::time_point now,
                        grpc::StatusCode code, const std::string& message) {
  // A stream's error while no message was outstanding counts in the phase it happened in.
  if (intended.value_or(now) >= measure_start_) {
    KindCounters& k =
        *counters_[static_cast<std::size_t>(mix_index_[static_cast<std::size_t>(kind)])];
    if (intended) {
      k.latency.record(
          static_cast<std::uint64_t>(std::max<std::int64_t>(0, ns_between(*intended, now))));
    }
    k.by_code[static_cast<std::size_t>(code_index(code))].fetch_add(1, std::memory_order_relaxed);
    const std::int64_t end = ns_between(measure_start_, now);
    std::int64_t seen = last_measured_end_ns_.load(std::memory_order_relaxed);
    while (end > seen &&
           !last_measured_end_ns_.compare_exchange_weak(seen, end, std::memory_order_relaxed)) {
    }
  }
  completed_.fetch_add(1, std::memory_order_relaxed);
  if (code != grpc::StatusCode::OK) {
    failed_.fetch_add(1, std::memory_order_relaxed);
    std::lock_guard lock(errors_mutex_);
    first_error_.try_emplace(code_name(code_index(code)), message);
  }
}

void LoadRunner::complete(Call* call, const grpc::Status& status) {
  record(call->kind, call->intended, Clock::now(), status.error_code(), status.error_message());
  const int connection = call->connection;
  delete call;
  if (!options_.rate && !stopping_) closed_loop_next(connection);
  outstanding_.fetch_sub(1);  // after the next call started: zero means the run is over
}

// gRPC may run a call's callback on the thread that starts the next call; those calls are
// started by the outermost frame, so that the stack never grows.
void LoadRunner::closed_loop_next(int connection) {
  thread_local int depth = 0;
  thread_local std::vector<int> deferred;
  if (depth > 0) {
    outstanding_.fetch_add(1);  // held until the outer frame starts it
    deferred.push_back(connection);
    return;
  }
  ++depth;
  auto start = [this](int c) {
    const Clock::time_point now = Clock::now();
    if (!past_end(now)) issue(c, now);
  };
  start(connection);
  while (!deferred.empty()) {
    const int c = deferred.back();
    deferred.pop_back();
    start(c);
    outstanding_.fetch_sub(1);
  }
  --depth;
}

// One stream per connection; the progress line's "in flight" counts the open streams.
void LoadRunner::run_streams() {
  const Kind kind = options_.mix.front().kind;
  std::vector<std::unique_ptr<SpeedLimitStream>> streams;
  for (int c = 0; c < options_.connections; ++c) {
    StreamHooks hooks;
    hooks.admit = [this](Clock::time_point intended) {
      return !past_end(intended) && admit(intended);
    };
    hooks.record = [this, kind](std::optional<Clock::time_point> intended, Clock::time_point now,
                                grpc::StatusCode code, const std::string& message) {
      record(kind, intended, now, code, message);
    };
    hooks.timing = [this](Clock::time_point intended, Clock::time_point sent,
                          Clock::time_point replied) {
      if (intended < measure_start_) return;
      send_delay_.record(
          static_cast<std::uint64_t>(std::max<std::int64_t>(0, ns_between(intended, sent))));
      round_trip_.record(
          static_cast<std::uint64_t>(std::max<std::int64_t>(0, ns_between(sent, replied))));
    };
    // The streams start a second apart on the trajectory (a quarter of its period).
    streams.push_back(workloads_.speed_limit_stream(
        c, static_cast<double>(c), id_prefix_ + std::to_string(next_id_.fetch_add(1)),
        std::move(hooks)));
    outstanding_.fetch_add(1);
  }
  for (auto& stream : streams) stream->start();
  const Clock::duration deadline = seconds(options_.deadline_s);
  for (std::size_t open = streams.size(); open > 0;) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
    const Clock::time_point now = Clock::now();
    open = 0;
    for (auto& stream : streams) {
      if (stream->done()) continue;
      ++open;
      stream->cancel_if_waiting_longer(deadline, now);
    }
    outstanding_ = static_cast<std::int64_t>(open);
  }
}

void LoadRunner::run_open_loop() {
  std::mt19937_64 random(options_.seed * 7919 + 1);
  std::exponential_distribution<double> gap(*options_.rate);
  Clock::time_point t = start_;
  int connection = 0;
  while (!stopping_) {
    t += seconds(gap(random));
    if (past_end(t)) break;
    std::this_thread::sleep_until(t);
    while (outstanding_.load() >= options_.max_in_flight && !stopping_) {
      std::this_thread::sleep_for(std::chrono::microseconds(100));
    }
    if (!issue(connection, t)) break;
    connection = (connection + 1) % options_.connections;
  }
}

void LoadRunner::monitor(std::ostream* progress) {
  Clock::time_point next_line = start_ + std::chrono::seconds(1);
  std::uint64_t last_completed = 0;
  while (!finished_) {
    const Clock::time_point wake = sampled_start_ ? next_line : std::min(next_line, measure_start_);
    std::this_thread::sleep_until(std::min(wake, Clock::now() + std::chrono::milliseconds(10)));
    const Clock::time_point now = Clock::now();
    if (!sampled_start_ && now >= measure_start_) {
      client_cpu_start_ = client_cpu_s();
      if (server_cpu_.available()) server_cpu_start_ = server_cpu_.read(server_cpu_error_);
      sampled_start_ = true;
    }
    if (now >= next_line) {
      next_line += std::chrono::seconds(1);
      const std::uint64_t completed = completed_.load();
      if (progress) {
        char line[200];
        std::snprintf(line, sizeof(line),
                      "safetymap-load: %5.1f s %-9s %10llu calls %9.0f calls/s %6llu errors %6lld "
                      "in flight\n",
                      std::chrono::duration<double>(now - start_).count(),
                      now < measure_start_ ? "warm-up" : "measuring",
                      static_cast<unsigned long long>(completed),
                      static_cast<double>(completed - last_completed),
                      static_cast<unsigned long long>(failed_.load()),
                      static_cast<long long>(outstanding_.load()));
        *progress << line << std::flush;
      }
      last_completed = completed;
    }
  }
}

RunResult LoadRunner::run(std::ostream* progress) {
  start_ = Clock::now();
  measure_start_ = start_ + seconds(options_.warmup_s);
  if (options_.duration_s) measure_end_ = measure_start_ + seconds(*options_.duration_s);
  std::thread monitor_thread([this, progress] { monitor(progress); });
  if (options_.streams()) {
    run_streams();
  } else if (options_.rate) {
    run_open_loop();
  } else {
    for (int c = 0; c < options_.connections; ++c) {
      for (int k = 0; k < options_.in_flight; ++k) closed_loop_next(c);
    }
  }
  while (outstanding_.load() > 0) std::this_thread::sleep_for(std::chrono::milliseconds(1));
  const Clock::time_point end = Clock::now();
  finished_ = true;
  monitor_thread.join();

  RunResult result;
  if (!sampled_start_) client_cpu_start_ = client_cpu_s();
  result.client_cpu_s = client_cpu_s() - client_cpu_start_;
  if (server_cpu_.available() && sampled_start_ && server_cpu_start_) {
    std::string error;
    if (const auto now_cpu = server_cpu_.read(error)) {
      result.server_cpu_s = *now_cpu - *server_cpu_start_;
    } else {
      result.server_cpu_error = error;
    }
  } else if (server_cpu_.available()) {
    result.server_cpu_error =
        server_cpu_error_.empty() ? "the run ended before the measured phase" : server_cpu_error_;
  }
  const std::int64_t last = last_measured_end_ns_.load();
  result.measured_s =
      last > 0 ? 1e-9 * static_cast<double>(last)
               : std::max(0.0, std::chrono::duration<double>(end - measure_start_).count());
  for (std::size_t i = 0; i < options_.mix.size(); ++i) {
    KindResult k;
    k.kind = options_.mix[i].kind;
    k.latency->add(counters_[i]->latency);
    for (int c = 0; c <= kStatusCodes; ++c) {
      const std::uint64_t n = counters_[i]->by_code[static_cast<std::size_t>(c)].load();
      if (n == 0) continue;
      k.status[code_name(c)] += n;
      result.status[code_name(c)] += n;
      k.calls += n;
      if (c != 0) result.errors += n;
    }
    result.calls += k.calls;
    result.latency->add(*k.latency);
    result.kinds.push_back(std::move(k));
  }
  if (options_.streams() && options_.rate_hz) {
    result.send_delay = std::make_unique<LatencyHistogram>();
    result.send_delay->add(send_delay_);
    result.round_trip = std::make_unique<LatencyHistogram>();
    result.round_trip->add(round_trip_);
  }
  std::lock_guard lock(errors_mutex_);
  result.first_error = first_error_;
  return result;
}

}  // namespace safetymap::load
