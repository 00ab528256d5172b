#include "server/config.hpp"

#include <arpa/inet.h>
#include <netinet/in.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <climits>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <functional>
#include <optional>
#include <sstream>

#include "core/common/json.hpp"
#include "engine/time_optimal.hpp"
#include "storage/store_url.hpp"

namespace safetymap::server {
namespace {

// One setting: its name (flag and config key), help, and how to store a value given as text.
struct Option {
  const char* name;
  const char* help;
  bool boolean;
  std::function<void(ServerConfig&, const std::string&)> set;
};

// Every numeric setting has a range; a value outside it is refused, naming it as given.
std::int64_t parse_int(const std::string& name, const std::string& text, std::int64_t min,
                       std::int64_t max) {
  const std::string range = "an integer from " + std::to_string(min) + " to " + std::to_string(max);
  errno = 0;
  char* end = nullptr;
  const long long v = std::strtoll(text.c_str(), &end, 10);
  if (text.empty() || *end != '\0' || std::isspace(static_cast<unsigned char>(text[0]))) {
    throw ConfigError(name + ": '" + text + "' must be " + range);
  }
  if (errno == ERANGE || v < min || v > max) {
    throw ConfigError(name + ": '" + text + "' is out of range; it must be " + range);
  }
  return v;
}

double parse_seconds(const std::string& name, const std::string& text, double max) {
  char* end = nullptr;
  const double v = std::strtod(text.c_str(), &end);
  const std::string range = "a number of seconds from 0 to " + std::to_string(std::llround(max));
  if (text.empty() || *end != '\0' || std::isspace(static_cast<unsigned char>(text[0]))) {
    throw ConfigError(name + ": '" + text + "' must be " + range);
  }
  if (!(v >= 0 && v <= max))
    throw ConfigError(name + ": '" + text + "' is out of range; it must be " + range);
  return v;
}

bool parse_bool(const std::string& name, const std::string& text) {
  if (text == "true" || text == "1" || text.empty()) return true;
  if (text == "false" || text == "0") return false;
  throw ConfigError(name + ": '" + text + "' must be true or false");
}

std::string lowercase(std::string text) {
  for (char& c : text) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return text;
}

// A Host header value: host[:port], no scheme, path, spaces or control characters.
std::string checked_host(const std::string& name, const std::string& text) {
  const bool bad_char = std::any_of(text.begin(), text.end(), [](char c) {
    return std::isspace(static_cast<unsigned char>(c)) ||
           std::iscntrl(static_cast<unsigned char>(c)) || c == '/' || c == '@' || c == ',';
  });
  if (text.empty() || bad_char) {
    throw ConfigError(name + ": '" + text + "' must be a Host value, host[:port] (e.g. " +
                      "safetymap.example:8080)");
  }
  return lowercase(text);
}

// An Origin: http:// or https:// and a host[:port], nothing after it.
std::string checked_origin(const std::string& name, const std::string& text) {
  const std::string origin = lowercase(text);
  for (const char* scheme : {"http://", "https://"}) {
    const std::string prefix = scheme;
    if (origin.rfind(prefix, 0) != 0) continue;
    try {
      checked_host(name, origin.substr(prefix.size()));
    } catch (const ConfigError&) {
      break;
    }
    return origin;
  }
  throw ConfigError(name + ": '" + text +
                    "' must be an origin, http://host[:port] or https://host[:port] (no path)");
}

#define SM_STRING(field) [](ServerConfig& c, const std::string& v) { c.field = v; }
#define SM_INT(field, key, min, max) \
  [](ServerConfig& c, const std::string& v) { c.field = parse_int(key, v, min, max); }

constexpr std::int64_t kMaxBytes = std::int64_t{1} << 50;  // 1 PiB: database and cache sizes
constexpr std::int64_t kMaxThreads = 1024;
constexpr std::int64_t kMaxCount = 1'000'000;  // queue, batch, links, joints
constexpr double kMaxShutdownGraceS = 3600;

const std::vector<Option>& options() {
  static const std::vector<Option> list = {
      {"listen", "host:port to listen on (default 127.0.0.1:50051; port 0: any free port)", false,
       SM_STRING(listen)},
      {"db",
       "database: an SQLite FILE or sqlite:FILE (default ./safetymap.db), or PostgreSQL as "
       "postgresql://... or 'host=... dbname=...' (see docs/storage.md)",
       false, SM_STRING(db)},
      {"db-password-file",
       "file whose first line is the PostgreSQL password, mode 0600 (else libpq's PGPASSFILE, "
       "PGPASSWORD)",
       false, SM_STRING(db_password_file)},
      {"db-max-bytes",
       "size limit of an SQLite database; writes beyond it get RESOURCE_EXHAUSTED (default 0: "
       "none)",
       false, SM_INT(db_max_bytes, "db-max-bytes", 0, kMaxBytes)},
      {"db-timeout-seconds",
       "PostgreSQL: how long each wait for the database (a statement, connecting) of a call "
       "without a deadline, and of the server's own checks, may last before UNAVAILABLE; a "
       "call's deadline bounds its own (default 30)",
       false,
       [](ServerConfig& c, const std::string& v) {
         c.db_timeout_s = parse_seconds("db-timeout-seconds", v, 86400);
       }},
      {"db-prepared-statements",
       "PostgreSQL: statements each connection prepares once and keeps (default 64; 0: none, "
       "for a pooler in transaction mode that cannot keep them)",
       false, SM_INT(db_prepared_statements, "db-prepared-statements", 0, 100000)},
      {"port-file", "write the bound port to this file once listening", false,
       SM_STRING(port_file)},
      {"threads", "worker threads for blocking calls (default 0: 2 x cores, at least 4)", false,
       [](ServerConfig& c, const std::string& v) {
         c.threads = static_cast<int>(parse_int("threads", v, 0, kMaxThreads));
       }},
      {"build-threads", "threads per map build (default 0: every core)", false,
       [](ServerConfig& c, const std::string& v) {
         c.build_threads = static_cast<int>(parse_int("build-threads", v, 0, kMaxThreads));
       }},
      {"trajectory-threads",
       "threads per TIME_OPTIMAL CheckTrajectory (default 0: every core; the result does not "
       "depend on it)",
       false,
       [](ServerConfig& c, const std::string& v) {
         c.trajectory_threads = static_cast<int>(
             parse_int("trajectory-threads", v, 0, engine::kMaxTimeOptimalThreads));
       }},
      {"max-message-bytes", "largest reply message (default 64 MiB; requests: --max-request-bytes)",
       false, SM_INT(max_message_bytes, "max-message-bytes", 1024, INT32_MAX)},
      {"max-queue", "blocking calls waiting for a worker before RESOURCE_EXHAUSTED (default 1024)",
       false, SM_INT(max_queue, "max-queue", 1, kMaxCount)},
      {"max-batch", "configurations per QueryPoint (default 1000)", false,
       SM_INT(max_batch, "max-batch", 1, kMaxCount)},
      {"max-points", "points of interest per request (default 64)", false,
       SM_INT(max_points, "max-points", 0, 10000)},
      {"max-regions", "body regions per request (default 64)", false,
       SM_INT(max_regions, "max-regions", 0, 10000)},
      {"max-trajectory-grid",
       "grid intervals of a TIME_OPTIMAL CheckTrajectory (default 20000; 2 to 200000)", false,
       SM_INT(max_trajectory_grid, "max-trajectory-grid", 2, 200'000)},
      {"max-trajectory-output-samples",
       "samples of a TIME_OPTIMAL CheckTrajectory's timed trajectory (default 100000)", false,
       SM_INT(max_trajectory_output_samples, "max-trajectory-output-samples", 2, 10'000'000)},
      {"max-samples", "samples per map (default 2000000)", false,
       SM_INT(max_samples, "max-samples", 1, 1'000'000'000)},
      {"max-directions", "directions per map (default 64)", false,
       SM_INT(max_directions, "max-directions", 1, 10000)},
      {"max-urdf-bytes", "URDF text size (default 4 MiB)", false,
       SM_INT(max_urdf_bytes, "max-urdf-bytes", 1, std::int64_t{1} << 30)},
      {"max-links", "<link> elements per URDF (default 1000)", false,
       SM_INT(max_links, "max-links", 1, kMaxCount)},
      {"max-joints", "<joint> elements per URDF (default 1000)", false,
       SM_INT(max_joints, "max-joints", 0, kMaxCount)},
      {"max-xml-depth", "URDF element nesting, checked before parsing (default 64)", false,
       SM_INT(max_xml_depth, "max-xml-depth", 2, 10000)},
      {"max-name-bytes", "bytes of every string field of a request but the URDF (default 256)",
       false, SM_INT(max_name_bytes, "max-name-bytes", 1, 65536)},
      {"map-cache-bytes", "in-memory map cache (default 1 GiB)", false,
       SM_INT(map_cache_bytes, "map-cache-bytes", 0, kMaxBytes)},
      {"shutdown-grace", "seconds in-flight calls may take to finish on SIGTERM (default 10)",
       false,
       [](ServerConfig& c, const std::string& v) {
         c.shutdown_grace_s = parse_seconds("shutdown-grace", v, kMaxShutdownGraceS);
       }},
      {"tls-cert", "PEM server certificate chain (TLS when given with --tls-key)", false,
       SM_STRING(tls_cert)},
      {"tls-key", "PEM server private key", false, SM_STRING(tls_key)},
      {"tls-client-ca", "PEM CA bundle; clients must present a certificate it signed (mTLS)", false,
       SM_STRING(tls_client_ca)},
      {"tokens-file",
       "file of 'admin TOKEN' / 'reader TOKEN' lines, mode 0600 (see docs/security.md)", false,
       SM_STRING(tokens_file)},
      {"log-level", "trace, debug, info (default), warn, error, critical, off", false,
       SM_STRING(log_level)},
      {"log-format", "text (default) or json", false, SM_STRING(log_format)},
      {"reflection", "enable gRPC server reflection", true,
       [](ServerConfig& c, const std::string& v) { c.reflection = parse_bool("reflection", v); }},
      {"no-shipped-robots", "do not register robots/ in a new database", true,
       [](ServerConfig& c, const std::string& v) {
         c.shipped_robots = !parse_bool("no-shipped-robots", v);
       }},
      {"metrics-listen",
       "serve Prometheus metrics over HTTP at [HOST:]PORT/metrics (default: off; "
       "loopback only unless --metrics-allow-remote)",
       false, SM_STRING(metrics_listen)},
      {"metrics-allow-remote",
       "let --metrics-listen bind a non-loopback address (the endpoint has no "
       "authentication)",
       true,
       [](ServerConfig& c, const std::string& v) {
         c.metrics_allow_remote = parse_bool("metrics-allow-remote", v);
       }},
      {"http-listen",
       "serve the dashboard and the JSON API (POST /v1/METHOD) over HTTP at [HOST:]PORT "
       "(default: off; loopback only unless --http-allow-remote; TLS with --tls-cert/--tls-key)",
       false, SM_STRING(http_listen)},
      {"http-allow-remote",
       "let --http-listen bind a non-loopback address (use tokens and TLS there)", true,
       [](ServerConfig& c, const std::string& v) {
         c.http_allow_remote = parse_bool("http-allow-remote", v);
       }},
      {"http-root", "directory of the dashboard's files (default: the shipped web/)", false,
       SM_STRING(http_root)},
      {"http-allow-origin",
       "an Origin (scheme://host[:port]) whose pages may call the JSON API besides the server's "
       "own; repeatable (docs/security.md, \"Origin and Host\")",
       false,
       [](ServerConfig& c, const std::string& v) {
         c.http_allow_origins.push_back(checked_origin("http-allow-origin", v));
       }},
      {"http-allow-host",
       "a Host header value (host[:port]) accepted besides the listen address; repeatable", false,
       [](ServerConfig& c, const std::string& v) {
         c.http_allow_hosts.push_back(checked_host("http-allow-host", v));
       }},
      {"http-max-connections", "open HTTP connections at once; more get 503 (default 256)", false,
       SM_INT(http_max_connections, "http-max-connections", 1, 100000)},
      {"http-max-connections-per-peer",
       "open HTTP connections of one client address; more get 503 (default 64)", false,
       SM_INT(http_max_connections_per_peer, "http-max-connections-per-peer", 1, 100000)},
      {"http-request-seconds",
       "an HTTP request's head and body must arrive within this time, else 408 (default 10)", false,
       [](ServerConfig& c, const std::string& v) {
         c.http_request_s = parse_seconds("http-request-seconds", v, 3600);
         if (c.http_request_s < 0.1) {
           throw ConfigError("http-request-seconds: '" + v + "' must be at least 0.1");
         }
       }},
      // Resource bounds (docs/reliability.md, "Memory and fairness").
      {"max-memory",
       "memory budget of the whole server: the map cache plus every call's request, scratch "
       "space and unsent reply (default 4 GiB)",
       false, SM_INT(max_memory, "max-memory", 64 << 20, kMaxBytes)},
      {"max-caller-memory",
       "share of the calls' budget one caller may hold (default 0: half of it)", false,
       SM_INT(max_caller_memory, "max-caller-memory", 0, kMaxBytes)},
      {"max-request-bytes",
       "largest request message, after decompression (default 0: max-urdf-bytes + 4 MiB)", false,
       SM_INT(max_request_bytes, "max-request-bytes", 0, INT32_MAX)},
      {"heavy-threads",
       "worker threads for map builds, GetMap, UpdatePayload and CheckTrajectory, at a lower CPU "
       "priority (default 0: the cores, at least 4)",
       false,
       [](ServerConfig& c, const std::string& v) {
         c.heavy_threads = static_cast<int>(parse_int("heavy-threads", v, 0, kMaxThreads));
       }},
      {"max-heavy-calls-per-caller",
       "map builds, GetMap, UpdatePayload and CheckTrajectory calls of one caller that run at "
       "once; the others wait their turn (default 2)",
       false, SM_INT(max_heavy_calls_per_caller, "max-heavy-calls-per-caller", 1, kMaxThreads)},
      {"max-queue-per-caller",
       "calls of one caller waiting for a worker before RESOURCE_EXHAUSTED (default 64)", false,
       SM_INT(max_queue_per_caller, "max-queue-per-caller", 1, kMaxCount)},
      {"stalled-reply-seconds",
       "cancel a finished call whose client has not taken its reply after this many "
       "seconds (default 30)",
       false,
       [](ServerConfig& c, const std::string& v) {
         c.stalled_reply_s = parse_seconds("stalled-reply-seconds", v, 86400);
       }},
      {"max-streams-per-connection", "concurrent calls on one client connection (default 64)",
       false, SM_INT(max_streams_per_connection, "max-streams-per-connection", 1, 100000)},
      {"max-speed-limit-streams-per-caller",
       "StreamSpeedLimit streams one caller may have open at once (default 256)", false,
       SM_INT(max_speed_limit_streams_per_caller, "max-speed-limit-streams-per-caller", 1,
              1000000)},
      {"max-speed-limit-streams-per-connection",
       "StreamSpeedLimit streams open at once on one client connection (default 32)", false,
       SM_INT(max_speed_limit_streams_per_connection, "max-speed-limit-streams-per-connection", 1,
              100000)},
      {"stream-idle-seconds",
       "end a StreamSpeedLimit stream whose first message has not come after this many seconds "
       "(default 10)",
       false,
       [](ServerConfig& c, const std::string& v) {
         c.stream_idle_s = parse_seconds("stream-idle-seconds", v, 3600);
       }},
  };
  return list;
}

#undef SM_STRING
#undef SM_INT

const Option& find_option(const std::string& name) {
  for (const Option& o : options()) {
    if (name == o.name) return o;
  }
  throw ConfigError("unknown setting '" + name + "' (see safetymapd --help)");
}

// Settings given any number of times, each adding a value (a list in the config file).
bool repeatable(const Option& option) {
  const std::string name = option.name;
  return name == "http-allow-origin" || name == "http-allow-host";
}

// Config file values as text: strings as is, numbers in full, booleans as true/false.
void apply_file(ServerConfig& config, const std::string& path) {
  std::ifstream file(path);
  if (!file) throw ConfigError("--config: cannot read '" + path + "'");
  std::stringstream text;
  text << file.rdbuf();
  Json doc;
  try {
    doc = parse_json(text.str(), path);
  } catch (const std::exception& e) {
    throw ConfigError(e.what());
  }
  if (!doc.is_object()) throw ConfigError(path + ": expected a JSON object");
  for (const auto& [key, value] : doc.items()) {
    const Option& option = find_option(key);
    if (value.is_array() && repeatable(option)) {  // {"http-allow-host": ["a:80", "b:80"]}
      for (const auto& item : value) {
        if (!item.is_string()) throw ConfigError(path + ": '" + key + "' must list strings");
        option.set(config, item.get<std::string>());
      }
      continue;
    }
    std::string v;
    if (value.is_string()) {
      v = value.get<std::string>();
    } else if (value.is_boolean()) {
      v = value.get<bool>() ? "true" : "false";
    } else if (value.is_number()) {
      v = json_text(value);  // integers exactly, other numbers with 17 digits
    } else {
      throw ConfigError(path + ": '" + key + "' must be a string, number or boolean");
    }
    option.set(config, v);
  }
}

int parse_port(const std::string& text) {
  if (text.empty() || text.size() > 5 ||
      text.find_first_not_of("0123456789") != std::string::npos) {
    throw std::invalid_argument("port '" + text + "' must be a number from 0 to 65535");
  }
  const int port = std::stoi(text);
  if (port > 65535)
    throw std::invalid_argument("port '" + text + "' must be a number from 0 to 65535");
  return port;
}

// An HTTP endpoint binds loopback unless remote access is asked for with `allow_flag`.
void check_http_listen(const std::string& flag, const std::string& listen, bool allow_remote,
                       const std::string& allow_flag, const std::string& why) {
  if (listen.empty()) {
    if (allow_remote) throw ConfigError(allow_flag + " needs " + flag);
    return;
  }
  HttpAddress address;
  try {
    address = parse_http_address(listen);
  } catch (const std::invalid_argument& e) {
    throw ConfigError(flag + ": '" + listen + "': " + e.what());
  }
  if (!allow_remote && !is_loopback_host(address.host)) {
    throw ConfigError(flag + ": '" + listen +
                      "' is not a loopback address (127.0.0.0/8, ::1, localhost); " + why +
                      ", add --" + allow_flag + " to serve it there");
  }
}

// The map cache lives inside the memory budget, and a request fits a URDF.
void check_memory(const ServerConfig& config) {
  if (config.db_timeout_s < 0.1) {
    throw ConfigError("db-timeout-seconds: " + std::to_string(config.db_timeout_s) +
                      " must be at least 0.1 (a statement needs time to be answered)");
  }
  if (config.stalled_reply_s < 1) {
    throw ConfigError("stalled-reply-seconds: " + std::to_string(config.stalled_reply_s) +
                      " must be at least 1 (a reply needs time to reach its client)");
  }
  if (config.stream_idle_s < 0.1) {
    throw ConfigError("stream-idle-seconds: " + std::to_string(config.stream_idle_s) +
                      " must be at least 0.1 (a client needs time to send its first message)");
  }
  constexpr std::int64_t kMinCallBytes = 64 << 20;
  if (config.max_memory - config.map_cache_bytes < kMinCallBytes) {
    throw ConfigError("max-memory: " + std::to_string(config.max_memory) +
                      " must exceed map-cache-bytes (" + std::to_string(config.map_cache_bytes) +
                      ") by at least 64 MiB, the calls' share");
  }
  if (config.max_caller_memory > config.max_memory - config.map_cache_bytes) {
    throw ConfigError("max-caller-memory: " + std::to_string(config.max_caller_memory) +
                      " is more than the calls' share of max-memory (" +
                      std::to_string(config.max_memory - config.map_cache_bytes) + ")");
  }
  constexpr std::int64_t kRequestFraming = 64 << 10;  // the request's fields around the URDF
  if (config.max_request_bytes != 0 &&
      config.max_request_bytes < config.max_urdf_bytes + kRequestFraming) {
    throw ConfigError("max-request-bytes: " + std::to_string(config.max_request_bytes) +
                      " must be at least max-urdf-bytes (" + std::to_string(config.max_urdf_bytes) +
                      ") + 64 KiB, so that a URDF of the largest size can be registered");
  }
}

}  // namespace

ServerConfig parse_config(int argc, char** argv, bool& help) {
  help = false;
  // The config file first, wherever --config appears, so that flags override it.
  ServerConfig config;
  std::vector<std::pair<std::string, std::optional<std::string>>> flags;
  for (int i = 1; i < argc; ++i) {
    std::string arg = argv[i];
    if (arg == "--help" || arg == "-h") {
      help = true;
      return config;
    }
    if (arg.rfind("--", 0) != 0) throw ConfigError("unexpected argument '" + arg + "'");
    std::string name = arg.substr(2);
    std::optional<std::string> value;
    if (const auto eq = name.find('='); eq != std::string::npos) {
      value = name.substr(eq + 1);
      name = name.substr(0, eq);
    }
    const bool boolean = name != "config" && find_option(name).boolean;
    if (!value && !boolean) {
      if (i + 1 >= argc) throw ConfigError("--" + name + " needs a value");
      value = argv[++i];
    }
    flags.emplace_back(name, value);
  }
  for (const auto& [name, value] : flags) {
    if (name == "config") apply_file(config, *value);
  }
  for (const auto& [name, value] : flags) {
    if (name != "config") find_option(name).set(config, value.value_or(""));
  }
  if (config.log_format != "text" && config.log_format != "json") {
    throw ConfigError("log-format: '" + config.log_format + "' must be text or json");
  }
  if (config.tls_cert.empty() != config.tls_key.empty()) {
    throw ConfigError("tls-cert and tls-key must be given together");
  }
  if (!config.tls_client_ca.empty() && config.tls_cert.empty()) {
    throw ConfigError("tls-client-ca needs tls-cert and tls-key");
  }
  try {
    storage::parse_store_location(config.db, "db");
  } catch (const storage::StorageError& e) {
    throw ConfigError(e.what());
  }
  check_http_listen("metrics-listen", config.metrics_listen, config.metrics_allow_remote,
                    "metrics-allow-remote", "the metrics endpoint has no authentication");
  check_http_listen("http-listen", config.http_listen, config.http_allow_remote,
                    "http-allow-remote",
                    "the dashboard answers every caller when no tokens are configured");
  if (!config.http_root.empty() && config.http_listen.empty()) {
    throw ConfigError("http-root needs http-listen");
  }
  check_memory(config);
  return config;
}

std::string config_usage() {
  std::string out =
      "usage: safetymapd [--config FILE.json] [flags]\n"
      "  The Safety Map gRPC server (safetymap.v1.SafetyMap, grpc.health.v1.Health).\n"
      "  A JSON config file takes the flag names as keys; flags override it.\n";
  for (const Option& o : options()) {
    out += std::string("  --") + o.name + (o.boolean ? "" : " VALUE") + "\n      " + o.help + "\n";
  }
  return out;
}

HttpAddress parse_http_address(const std::string& text) {
  HttpAddress address;
  if (text.empty()) throw std::invalid_argument("empty address; give PORT or HOST:PORT");
  if (text[0] == '[') {
    const auto close = text.find(']');
    if (close == std::string::npos || close + 1 >= text.size() || text[close + 1] != ':') {
      throw std::invalid_argument("an IPv6 address must be written [ADDRESS]:PORT");
    }
    address.host = text.substr(1, close - 1);
    address.port = parse_port(text.substr(close + 2));
    return address;
  }
  const auto colon = text.rfind(':');
  if (colon == std::string::npos) {
    address.port = parse_port(text);
    return address;
  }
  address.host = text.substr(0, colon);
  if (address.host.find(':') != std::string::npos) {
    throw std::invalid_argument("an IPv6 address must be written [ADDRESS]:PORT");
  }
  address.port = parse_port(text.substr(colon + 1));
  return address;
}

bool is_loopback_host(const std::string& host) {
  if (host.empty() || host == "localhost") return true;
  in_addr v4{};
  if (inet_pton(AF_INET, host.c_str(), &v4) == 1) return (ntohl(v4.s_addr) >> 24) == 127;
  in6_addr v6{};
  if (inet_pton(AF_INET6, host.c_str(), &v6) == 1) {
    if (IN6_IS_ADDR_LOOPBACK(&v6)) return true;
    return IN6_IS_ADDR_V4MAPPED(&v6) && v6.s6_addr[12] == 127;
  }
  return false;  // any other name: it may resolve to a public interface
}

}  // namespace safetymap::server
