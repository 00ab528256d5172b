#include "load/load_options.hpp"

#include <cmath>
#include <sstream>

#include "cli/flags/shared_flags.hpp"

namespace safetymap::load {
namespace {

using client::UsageError;

std::optional<double> seconds_flag(const client::Args& args, const std::string& name,
                                   bool zero_allowed) {
  const auto v = args.number(name);
  if (!v) return std::nullopt;
  if (!std::isfinite(*v) || *v < 0 || (*v == 0 && !zero_allowed)) {
    throw UsageError("--" + name + ": '" + *args.get(name) + "' must be a number of seconds " +
                     (zero_allowed ? ">= 0" : "> 0"));
  }
  return v;
}

std::vector<double> numbers(const client::Args& args, const std::string& name, int count) {
  const Eigen::VectorXd v = *args.numbers(name, count);
  return {v.data(), v.data() + v.size()};
}

std::optional<Kind> kind_from(const std::string& name) {
  for (const Kind k : kKinds) {
    if (name == kind_name(k)) return k;
  }
  return std::nullopt;
}

std::vector<WeightedKind> parse_mix(const std::string& text) {
  std::vector<WeightedKind> mix;
  std::stringstream stream(text);
  std::string item;
  while (std::getline(stream, item, ',')) {
    const auto eq = item.find('=');
    const std::string name = item.substr(0, eq);
    const auto kind = kind_from(name);
    if (!kind || *kind == Kind::kSpeedLimit) {
      throw UsageError(
          "--mix: '" + name + "' is not one of query, payload, map, health" +
          (kind ? " (speed-limit is a stream workload: give it with --workload)" : ""));
    }
    const std::string weight = eq == std::string::npos ? "" : item.substr(eq + 1);
    if (weight.empty() || weight.size() > 6 ||
        weight.find_first_not_of("0123456789") != std::string::npos || std::stoi(weight) < 1) {
      throw UsageError("--mix: '" + item +
                       "' must be KIND=WEIGHT with an integer weight from 1 to 999999");
    }
    for (const WeightedKind& w : mix) {
      if (w.kind == *kind) throw UsageError("--mix: '" + name + "' is given twice");
    }
    mix.push_back({*kind, std::stoi(weight)});
  }
  if (mix.empty())
    throw UsageError("--mix: give KIND=WEIGHT items, e.g. query=8,health=1,payload=1");
  return mix;
}

}  // namespace

const char* kind_name(Kind kind) {
  switch (kind) {
    case Kind::kQuery:
      return "query";
    case Kind::kPayload:
      return "payload";
    case Kind::kMap:
      return "map";
    case Kind::kHealth:
      return "health";
    case Kind::kSpeedLimit:
      return "speed-limit";
  }
  return "?";
}

bool LoadOptions::uses(Kind kind) const {
  for (const WeightedKind& w : mix) {
    if (w.kind == kind) return true;
  }
  return false;
}

const std::vector<client::FlagSpec>& load_flags() {
  // The payload and its points of interest: the flags of `safetymap query` and `payload`
  // (query: payload included; payload: --payload-mass required).
  static const std::vector<client::FlagSpec> list = client::concat(
      client::payload_flags(),
      {
          {"server", true, false,
           "host:port of safetymapd (default 127.0.0.1:50051; other hosts only when given here); "
           "dns:///name:port or ipv4:a:port,b:port spread the calls over every address"},
          {"workload", true, false,
           "query (default; QueryPoint), payload (UpdatePayload), map (GetMap), health "
           "(grpc.health.v1 Check, the empty baseline) or speed-limit (StreamSpeedLimit: one "
           "stream per connection)"},
          {"mix", true, false,
           "weighted mix instead of --workload, e.g. query=8,health=1,payload=1"},
          {"connections", true, false,
           "TCP connections (default 1); speed-limit: one stream on each"},
          {"in-flight", true, false, "closed loop: calls in flight per connection (default 1)"},
          {"rate", true, false,
           "open loop: Poisson arrivals at this many calls/s; latency counts from the scheduled "
           "time"},
          {"max-in-flight", true, false,
           "open loop: calls outstanding at most (default 10000); later arrivals wait"},
          {"warmup", true, false, "seconds of calls before measuring (default 1)"},
          {"duration", true, false, "seconds measured (default 10, or unbounded with --calls)"},
          {"calls", true, false,
           "calls measured at most (with --duration: whichever comes first); speed-limit: "
           "messages"},
          {"deadline", true, false,
           "seconds each call (and connecting) may take (default 10); speed-limit: each reply"},
          {"allow-errors", false, false, "exit 0 even when calls fail"},
          {"json", false, false, "print the report as one JSON object"},
          {"no-progress", false, false, "no progress lines on stderr"},
          {"metrics", true, false,
           "host:port of the server's --metrics-listen endpoint: server CPU per call"},
          {"server-pid", true, false,
           "pid of a local safetymapd: server CPU per call from /proc/PID/stat"},
          {"seed", true, false, "seed of the random configurations, arrivals and mix (default 1)"},
          {"robot", true, false, "query: robot name or id (default puma560)"},
          {"batch", true, false, "query: configurations per QueryPoint (default 1)"},
          {"q", true, false,
           "query: one configuration for every call (default: random ones within the joint "
           "limits)"},
          {"u", true, false, "query: motion direction x,y,z (default 1,0,0)"},
          {"axis", true, false, "query: x,y,z axis for omega_axis"},
          {"method", true, false, "query: exact (default), schur, rotation_locked or point_mass"},
          {"region", true, true,
           "ISO/TS 15066 body region (query: safe velocity; payload, map: figures)"},
          {"contact", true, false, "transient (default) or quasi_static"},
          {"map", true, false, "payload, map: the stored map's id (required for them)"},
          {"velocities", false, false, "payload: also omega_zero, omega_free and the lever arm"},
          {"health-service", true, false,
           "health: the service name checked (default: the whole server)"},
          {"whole-arm", false, false,
           "speed-limit: require link shapes on the robot (GetRobot), so that every state checks "
           "every link point as well as the tip (register it with --link-capsule or a URDF with "
           "<collision> primitives)"},
          {"rate-hz", true, false,
           "speed-limit: states sent per second on each stream (default: each as soon as the "
           "reply to the one before it has come)"},
      });
  return list;
}

LoadOptions load_options_from(const client::Args& args) {
  LoadOptions o;
  o.server = args.get("server").value_or(o.server);
  if (o.server.empty() || o.server.find(':') == std::string::npos) {
    throw UsageError("--server: '" + o.server + "' must be HOST:PORT");
  }
  if (args.has("workload") && args.has("mix"))
    throw UsageError("give --workload or --mix, not both");
  if (const auto mix = args.get("mix")) {
    o.mix = parse_mix(*mix);
  } else {
    const std::string name = args.get("workload").value_or("query");
    const auto kind = kind_from(name);
    if (!kind)
      throw UsageError("--workload: '" + name +
                       "' is not one of query, payload, map, health, speed-limit");
    o.mix = {{*kind, 1}};
  }
  o.connections = static_cast<int>(args.integer<std::int64_t>("connections", 1, 1000).value_or(1));
  o.rate = args.number("rate");
  if (o.rate && !(std::isfinite(*o.rate) && *o.rate > 0)) {
    throw UsageError("--rate: '" + *args.get("rate") +
                     "' must be a number of calls per second > 0");
  }
  if (o.rate && args.has("in-flight")) {
    throw UsageError(
        "--in-flight is for the closed loop; with --rate (open loop) use --max-in-flight");
  }
  if (!o.rate && args.has("max-in-flight"))
    throw UsageError("--max-in-flight needs --rate (open loop)");
  o.in_flight = static_cast<int>(args.integer<std::int64_t>("in-flight", 1, 100000).value_or(1));
  o.max_in_flight = static_cast<int>(
      args.integer<std::int64_t>("max-in-flight", 1, 1000000).value_or(o.max_in_flight));
  o.warmup_s = seconds_flag(args, "warmup", true).value_or(o.warmup_s);
  o.duration_s = seconds_flag(args, "duration", false);
  o.calls = args.integer<std::int64_t>("calls", 1, std::int64_t{1} << 50);
  if (!o.duration_s && !o.calls) o.duration_s = 10.0;
  o.deadline_s = seconds_flag(args, "deadline", false).value_or(o.deadline_s);
  o.allow_errors = args.has("allow-errors");
  o.json = args.has("json");
  o.progress = !args.has("no-progress");
  o.metrics = args.get("metrics").value_or("");
  if (args.has("metrics") && o.metrics.find(':') == std::string::npos) {
    throw UsageError("--metrics: '" + o.metrics +
                     "' must be HOST:PORT of the server's --metrics-listen");
  }
  if (const auto pid = args.integer<std::int64_t>("server-pid", 1, 1 << 30))
    o.server_pid = static_cast<int>(*pid);
  if (args.has("metrics") && o.server_pid)
    throw UsageError("give --metrics or --server-pid, not both");
  if (const auto seed = args.integer<std::int64_t>("seed", 0, std::int64_t{1} << 52))
    o.seed = static_cast<std::uint64_t>(*seed);

  o.robot = args.get("robot").value_or(o.robot);
  o.batch = static_cast<int>(args.integer<std::int64_t>("batch", 1, 1000000).value_or(1));
  if (args.has("q")) o.q = numbers(args, "q", 0);
  if (args.has("u")) o.u = numbers(args, "u", 3);
  if (args.has("axis")) o.axis = numbers(args, "axis", 3);
  o.method = args.get("method").value_or(o.method);
  if (o.method != "exact" && o.method != "schur" && o.method != "rotation_locked" &&
      o.method != "point_mass") {
    throw UsageError("--method: '" + o.method +
                     "' must be exact, schur, rotation_locked or point_mass");
  }
  o.payload = client::payload_from(args);
  o.points = client::points_from(args);
  o.regions = args.all("region");
  o.contact =
      client::contact_from(args) == ContactType::kQuasiStatic ? "quasi_static" : "transient";
  o.map_id = args.integer<std::int64_t>("map", 1, std::int64_t{1} << 52);
  o.velocities = args.has("velocities");
  o.health_service = args.get("health-service").value_or("");

  if ((o.uses(Kind::kPayload) || o.uses(Kind::kMap)) && !o.map_id) {
    throw UsageError(
        "the payload and map workloads need --map ID (a stored map; see safetymap build-map)");
  }
  if (o.uses(Kind::kPayload) && !o.payload)
    throw UsageError("the payload workload needs --payload-mass");
  o.rate_hz = args.number("rate-hz");
  if (o.rate_hz && !(std::isfinite(*o.rate_hz) && *o.rate_hz > 0 && *o.rate_hz <= 1e6)) {
    throw UsageError("--rate-hz: '" + *args.get("rate-hz") +
                     "' must be a number of messages per second from above 0 to 1000000");
  }
  o.whole_arm = args.has("whole-arm");
  if (o.whole_arm && !o.streams()) {
    throw UsageError("--whole-arm is for the speed-limit workload");
  }
  if (o.streams()) {
    for (const char* flag : {"rate", "in-flight", "max-in-flight", "batch", "q", "u", "axis",
                             "method", "map", "velocities", "health-service"}) {
      if (args.has(flag)) {
        throw UsageError(std::string("--") + flag +
                         " is not for the speed-limit workload (one stream per connection, "
                         "one message at a time; --rate-hz for a fixed rate)");
      }
    }
    if (o.regions.empty()) {
      throw UsageError(
          "the speed-limit workload needs --region (the body region that the points are "
          "compared with)");
    }
  } else if (o.rate_hz) {
    throw UsageError("--rate-hz is for the speed-limit workload; the others use --rate");
  }
  return o;
}

}  // namespace safetymap::load
