#pragma once
// spdlog set up for safetymapd: one line per event on stderr, as text (`event key=value ...`)
// or as one JSON object per line (`{"time":...,"level":...,"event":...,...}`).
#include <initializer_list>
#include <string>
#include <string_view>

#include <spdlog/spdlog.h>

namespace safetymap::server {

enum class LogFormat { kText, kJson };

/// Level: trace, debug, info, warn, error, critical, off. Throws std::invalid_argument.
void setup_logging(const std::string& level, LogFormat format);

/// One key and its value, already formatted; numbers and booleans are written unquoted.
struct LogField {
  std::string key;
  std::string value;
  bool quoted = true;

  static LogField text(std::string key, std::string value) {
    return {std::move(key), std::move(value), true};
  }
  static LogField number(std::string key, double value);
  static LogField integer(std::string key, long long value);
};

/// kNow: the line is on stderr when log_event returns. kBatched (the line of a successful
/// call): a background thread writes it, within 10 ms, together with the lines that arrive
/// meanwhile; any later kNow line and the end of the process write it first.
enum class LogWrite { kNow, kBatched };

/// Logs an event with fields (empty values are left out).
void log_event(spdlog::level::level_enum level, std::string_view event,
               std::initializer_list<LogField> fields = {}, LogWrite write = LogWrite::kNow);

}  // namespace safetymap::server
