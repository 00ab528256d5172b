#pragma once
// safetymap-load's settings from its flags. Every bad value is a UsageError naming the flag.
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "cli/flags/cli_args.hpp"
#include "core/payload/payload.hpp"

namespace safetymap::load {

/// The kinds of call the generator makes. kSpeedLimit is a stream workload (StreamSpeedLimit):
/// one stream per connection, a "call" is one message and its reply; it is not part of a mix.
enum class Kind { kQuery, kPayload, kMap, kHealth, kSpeedLimit };
inline constexpr Kind kKinds[] = {Kind::kQuery, Kind::kPayload, Kind::kMap, Kind::kHealth,
                                  Kind::kSpeedLimit};
const char* kind_name(Kind kind);

struct WeightedKind {
  Kind kind;
  int weight;
};

struct LoadOptions {
  std::string server = "127.0.0.1:50051";
  std::vector<WeightedKind> mix;  // one entry for a single workload
  int connections = 1;
  int in_flight = 1;           // per connection (closed loop)
  std::optional<double> rate;  // calls/s: open loop with Poisson arrivals
  int max_in_flight = 10000;   // open loop: calls outstanding at most
  double warmup_s = 1.0;
  std::optional<double> duration_s;  // measured phase; with calls, whichever ends first
  std::optional<std::int64_t> calls;
  double deadline_s = 10.0;  // per call
  bool allow_errors = false;
  bool json = false;
  bool progress = true;
  std::string metrics;            // the server's metrics endpoint host:port
  std::optional<int> server_pid;  // a local server: CPU from /proc/PID/stat
  std::uint64_t seed = 1;

  // QueryPoint
  std::string robot = "puma560";
  int batch = 1;
  std::optional<std::vector<double>> q;  // none: random configurations within the joint limits
  std::vector<double> u = {1, 0, 0};
  std::optional<std::vector<double>> axis;
  std::string method = "exact";
  // Payload (QueryPoint and UpdatePayload)
  std::optional<Payload> payload;       // --payload-mass, --payload-com, --payload-inertia
  std::vector<PointOfInterest> points;  // --poi [NAME=]x,y,z
  std::vector<std::string> regions;
  std::string contact = "transient";
  // UpdatePayload and GetMap
  std::optional<std::int64_t> map_id;
  bool velocities = false;
  // Check
  std::string health_service;
  // StreamSpeedLimit: messages per second per stream; none: each message as soon as the reply
  // to the one before it has come (saturation)
  std::optional<double> rate_hz;
  // StreamSpeedLimit: the robot must have link shapes, so every state checks the whole arm
  bool whole_arm = false;

  bool uses(Kind kind) const;
  bool streams() const { return uses(Kind::kSpeedLimit); }
};

/// The flags of safetymap-load.
const std::vector<client::FlagSpec>& load_flags();

/// Reads and checks the flags.
LoadOptions load_options_from(const client::Args& args);

}  // namespace safetymap::load
