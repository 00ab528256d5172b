#include "server/logging.hpp"

#include <pthread.h>
#include <unistd.h>

#include <cerrno>
#include <charconv>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <csignal>
#include <cstdio>
#include <mutex>
#include <stdexcept>
#include <thread>

#include <spdlog/pattern_formatter.h>
#include <spdlog/sinks/sink.h>

#include "core/common/json.hpp"

namespace safetymap::server {
namespace {

LogFormat g_format = LogFormat::kText;

// stderr, written in order. A line is written before log() returns, except the batched ones
// (the line of each successful call): a background thread writes those, at once when it is
// idle and otherwise gathering what arrives in the next kBatchInterval into one write, so that
// a busy server makes about a hundred write calls a second instead of one per call. Any other
// line, a flush and the end of the process write out every batched line before them.
class StderrSink final : public spdlog::sinks::sink {
 public:
  static constexpr std::chrono::milliseconds kBatchInterval{10};
  static constexpr std::size_t kMaxPendingBytes = 64 << 10;  // more: written by the caller

  StderrSink() : formatter_(std::make_unique<spdlog::pattern_formatter>()) {
    // The writer starts with every signal blocked: SIGTERM and SIGINT are for the thread that
    // waits for them (run_daemon), and logging is set up before that thread blocks them.
    sigset_t all, previous;
    sigfillset(&all);
    pthread_sigmask(SIG_BLOCK, &all, &previous);
    writer_ = std::thread([this] { write_batches(); });
    pthread_sigmask(SIG_SETMASK, &previous, nullptr);
  }
  ~StderrSink() override {
    {
      std::lock_guard lock(mutex_);
      stopping_ = true;
    }
    wake_.notify_one();
    writer_.join();  // writes what is left
  }

  void log(const spdlog::details::log_msg& msg) override { add(msg, false); }
  void log_batched(const spdlog::details::log_msg& msg) { add(msg, true); }
  void flush() override {
    std::lock_guard lock(mutex_);
    write_pending();
  }
  void set_pattern(const std::string& pattern) override {
    set_formatter(std::make_unique<spdlog::pattern_formatter>(pattern));
  }
  void set_formatter(std::unique_ptr<spdlog::formatter> formatter) override {
    std::lock_guard lock(mutex_);
    formatter_ = std::move(formatter);
  }

 private:
  void add(const spdlog::details::log_msg& msg, bool batched) {
    std::lock_guard lock(mutex_);
    formatter_->format(msg, pending_);
    if (!batched || pending_.size() > kMaxPendingBytes) {
      write_pending();
    } else if (writer_idle_) {
      writer_idle_ = false;
      wake_.notify_one();
    }
  }

  // With mutex_ held.
  void write_pending() {
    const char* data = pending_.data();
    std::size_t left = pending_.size();
    while (left > 0) {
      const ssize_t n = ::write(STDERR_FILENO, data, left);
      if (n < 0 && errno == EINTR) continue;
      if (n <= 0) break;  // nowhere to log to: drop the lines
      data += n;
      left -= static_cast<std::size_t>(n);
    }
    pending_.clear();
  }

  void write_batches() {
    std::unique_lock lock(mutex_);
    while (!stopping_) {
      writer_idle_ = pending_.size() == 0;
      wake_.wait(lock, [this] { return stopping_ || !writer_idle_; });
      write_pending();
      // Lines arriving now wait for the next write: under load, many of them in one.
      wake_.wait_for(lock, kBatchInterval, [this] { return stopping_; });
    }
    write_pending();
  }

  std::mutex mutex_;
  std::condition_variable wake_;
  std::unique_ptr<spdlog::formatter> formatter_;
  spdlog::memory_buf_t pending_;
  bool writer_idle_ = false;
  bool stopping_ = false;
  std::thread writer_;
};

std::shared_ptr<StderrSink> g_sink;

// Log lines never fail: text that is not UTF-8 is logged with U+FFFD in its place.
void json_string(std::string& out, std::string_view text) {
  out += safetymap::json_string(text, InvalidUtf8::kReplace);
}

// Text values are quoted only when they hold spaces, quotes or '='.
void text_value(std::string& out, const LogField& f) {
  if (!f.quoted || f.value.find_first_of(" \"=\n\t") == std::string::npos) {
    out += f.value;
  } else {
    json_string(out, f.value);
  }
}

}  // namespace

void setup_logging(const std::string& level, LogFormat format) {
  const auto parsed = spdlog::level::from_str(level);
  if (parsed == spdlog::level::off && level != "off") {
    throw std::invalid_argument("--log-level: '" + level +
                                "' is not one of trace, debug, info, warn, error, critical, off");
  }
  g_format = format;
  g_sink = std::make_shared<StderrSink>();
  auto logger = std::make_shared<spdlog::logger>("safetymapd", g_sink);
  spdlog::set_default_logger(logger);
  spdlog::set_level(parsed);
  spdlog::flush_on(spdlog::level::off);  // the sink writes every line itself (see StderrSink)
  if (format == LogFormat::kJson) {
    spdlog::set_pattern(R"({"time":"%Y-%m-%dT%H:%M:%S.%fZ","level":"%l",%v})",
                        spdlog::pattern_time_type::utc);
  } else {
    spdlog::set_pattern("%Y-%m-%dT%H:%M:%S.%e %l %v");
  }
}

LogField LogField::number(std::string key, double value) {
  if (!std::isfinite(value)) return {std::move(key), std::to_string(value), true};
  char buffer[32];
  // As printf's %.6g, without its locale and format parsing (one per call line).
  const auto end =
      std::to_chars(buffer, buffer + sizeof(buffer), value, std::chars_format::general, 6).ptr;
  return {std::move(key), std::string(buffer, end), false};
}

LogField LogField::integer(std::string key, long long value) {
  return {std::move(key), std::to_string(value), false};
}

void log_event(spdlog::level::level_enum level, std::string_view event,
               std::initializer_list<LogField> fields, LogWrite write) {
  if (!spdlog::should_log(level)) return;
  std::string line;
  if (g_format == LogFormat::kJson) {
    line += "\"event\":";
    json_string(line, event);
    for (const LogField& f : fields) {
      if (f.value.empty()) continue;
      line += ',';
      json_string(line, f.key);
      line += ':';
      if (f.quoted) {
        json_string(line, f.value);
      } else {
        line += f.value;
      }
    }
  } else {
    line += event;
    for (const LogField& f : fields) {
      if (f.value.empty()) continue;
      line += ' ' + f.key + '=';
      text_value(line, f);
    }
  }
  if (write == LogWrite::kBatched && g_sink) {
    g_sink->log_batched(
        spdlog::details::log_msg(spdlog::default_logger_raw()->name(), level, line));
  } else {
    spdlog::log(level, "{}", line);
  }
}

}  // namespace safetymap::server
