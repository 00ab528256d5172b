#pragma once
// safetymapd's settings: defaults, then an optional JSON config file (--config FILE, keys are
// the flag names: {"listen": "0.0.0.0:50051", "db": "/data/safetymap.db", "reflection": true}),
// then command-line flags (--name VALUE or --name=VALUE), each overriding the one before.
#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

namespace safetymap::server {

struct ServerConfig {
  std::string listen = "127.0.0.1:50051";  // host:port; port 0 picks a free port
  std::string db = "safetymap.db";         // SQLite file (":memory:": throwaway) or PostgreSQL DSN
  std::string db_password_file;   // PostgreSQL password, passed to libpq apart from the DSN
  std::int64_t db_max_bytes = 0;  // size limit of the SQLite file; 0: none
  std::int64_t db_prepared_statements = 64;  // PostgreSQL: kept prepared per connection; 0: none
  double db_timeout_s = 30.0;  // PostgreSQL: each wait for the database without a deadline
  std::string port_file;       // when set: the bound port is written here
  int threads = 0;             // worker pool for blocking calls; 0: 2 x cores (>= 4)
  int build_threads = 0;       // threads per map build; 0: every core
  int trajectory_threads = 0;  // threads per TIME_OPTIMAL CheckTrajectory; 0: every core
  std::int64_t max_message_bytes = 64 << 20;
  std::int64_t max_queue = 1024;         // blocking calls waiting for a worker
  std::int64_t max_batch = 1000;         // configurations per QueryPoint
  std::int64_t max_points = 64;          // points of interest per request
  std::int64_t max_regions = 64;         // body regions per request
  std::int64_t max_samples = 2'000'000;  // samples per map
  std::int64_t max_directions = 64;      // directions per map
  std::int64_t max_urdf_bytes = 4 << 20;
  std::int64_t max_links = 1000;      // <link> elements per URDF
  std::int64_t max_joints = 1000;     // <joint> elements per URDF
  std::int64_t max_xml_depth = 64;    // URDF element nesting
  std::int64_t max_name_bytes = 256;  // every string field of a request but the URDF
  std::int64_t map_cache_bytes = std::int64_t{1} << 30;
  double shutdown_grace_s = 10.0;                // in-flight calls may finish within this time
  std::string tls_cert, tls_key, tls_client_ca;  // PEM files; client CA turns on mutual TLS
  std::string tokens_file;                       // "role token" lines; see server/auth.hpp
  std::string log_level = "info";
  std::string log_format = "text";    // text or json
  bool reflection = false;            // gRPC server reflection
  bool shipped_robots = true;         // register robots/ when the database is new
  std::string metrics_listen;         // Prometheus endpoint host:port; empty: none
  bool metrics_allow_remote = false;  // let metrics_listen name a non-loopback host
  std::string http_listen;            // dashboard and JSON API host:port; empty: none
  bool http_allow_remote = false;     // let http_listen name a non-loopback host
  std::string http_root;              // the dashboard's files; empty: the shipped web/
  std::vector<std::string>
      http_allow_origins;  // Origins beside the server's own (scheme://host:port)
  std::vector<std::string> http_allow_hosts;        // Host values beside the listen address
  std::int64_t http_max_connections = 256;          // open HTTP connections, overall
  std::int64_t http_max_connections_per_peer = 64;  // open HTTP connections of one address
  double http_request_s = 10.0;  // a request's head and body must arrive within this time
  // Resource bounds (docs/reliability.md, "Memory and fairness").
  std::int64_t max_memory = std::int64_t{4} << 30;  // map cache + every call's reservations
  std::int64_t max_caller_memory = 0;               // one caller's share of the calls'; 0: half
  std::int64_t max_request_bytes = 0;  // a request after decompression; 0: urdf + 4 MiB
  std::int64_t request_limit() const {
    return max_request_bytes > 0 ? max_request_bytes : max_urdf_bytes + (4 << 20);
  }
  int heavy_threads = 0;                        // builds, GetMap, UpdatePayload; 0: cores, >= 4
  std::int64_t max_heavy_calls_per_caller = 2;  // running at once; the others wait
  std::int64_t max_queue_per_caller = 64;       // calls of one caller waiting for a worker
  double stalled_reply_s = 30.0;                // cancel a call whose reply is not taken by then
  std::int64_t max_streams_per_connection = 64;
  std::int64_t max_speed_limit_streams_per_caller = 256;     // StreamSpeedLimit streams open
  std::int64_t max_speed_limit_streams_per_connection = 32;  // at once
  double stream_idle_s = 10.0;  // end a stream whose first message has not come by then

  // TIME_OPTIMAL CheckTrajectory: grid intervals and samples of the timed trajectory.
  std::int64_t max_trajectory_grid = 20'000;
  std::int64_t max_trajectory_output_samples = 100'000;
};

class ConfigError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// Parses argv (and the --config file it names). Throws ConfigError naming the flag or key.
/// Sets `help` for --help.
ServerConfig parse_config(int argc, char** argv, bool& help);

/// Flag help text.
std::string config_usage();

/// The address of an HTTP listener (--http-listen, --metrics-listen).
struct HttpAddress {
  std::string host;  // numeric IPv4/IPv6 or a name; empty: 127.0.0.1
  int port = 0;      // 0: any free port
};

/// Parses "PORT", ":PORT", "HOST:PORT" or "[IPV6]:PORT". Throws std::invalid_argument saying
/// what is wrong.
HttpAddress parse_http_address(const std::string& text);

/// True for an empty host, "localhost", 127.0.0.0/8, ::1 and ::ffff:127.x.y.z.
bool is_loopback_host(const std::string& host);

}  // namespace safetymap::server
