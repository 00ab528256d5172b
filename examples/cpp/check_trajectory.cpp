// A joint trajectory checked through safetymapd (CheckTrajectory, docs/trajectory.md): reads a
// CSV of waypoints `t,q1..qn` (a header line is skipped), sends it with the body regions the
// robot may strike, and prints the velocity scaling factor a planner applies, where the limit
// binds, the joint-velocity factor and the retimed duration.
//
//   check_trajectory TRAJECTORY.csv --robot NAME [--server HOST:PORT] [--region NAME]...
//                    [--resolution N] [--tls-ca FILE]
//
// A server with --tokens-file wants a bearer token in SAFETYMAP_TOKEN.
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "client/library/client.hpp"

namespace {

namespace v1 = safetymap::v1;

struct Options {
  std::string csv, robot, server = "127.0.0.1:50051", tls_ca;
  std::vector<std::string> regions;
  int resolution = 4;
};

[[noreturn]] void usage(const std::string& problem) {
  std::fprintf(stderr,
               "check_trajectory: %s\nusage: check_trajectory TRAJECTORY.csv --robot NAME "
               "[--server HOST:PORT] [--region NAME]... [--resolution N] [--tls-ca FILE]\n",
               problem.c_str());
  std::exit(2);
}

Options parse(int argc, char** argv) {
  Options o;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    const bool has_value = i + 1 < argc;
    if (arg == "--robot" && has_value) {
      o.robot = argv[++i];
    } else if (arg == "--server" && has_value) {
      o.server = argv[++i];
    } else if (arg == "--region" && has_value) {
      o.regions.emplace_back(argv[++i]);
    } else if (arg == "--resolution" && has_value) {
      o.resolution = std::atoi(argv[++i]);
    } else if (arg == "--tls-ca" && has_value) {
      o.tls_ca = argv[++i];
    } else if (!arg.starts_with("--") && o.csv.empty()) {
      o.csv = arg;
    } else {
      usage("unknown or incomplete argument '" + arg + "'");
    }
  }
  if (o.csv.empty()) usage("give the trajectory's CSV file");
  if (o.robot.empty()) usage("give --robot");
  if (o.regions.empty()) o.regions = {"hand_fingers"};
  return o;
}

std::string read_file(const std::string& path) {
  std::ifstream file(path);
  if (!file) throw std::runtime_error("cannot read '" + path + "'");
  std::stringstream text;
  text << file.rdbuf();
  return text.str();
}

/// Waypoints of a CSV `t,q1..qn`; a first line that is not numbers is a header.
std::vector<v1::TrajectoryWaypoint> read_waypoints(const std::string& path) {
  std::istringstream lines(read_file(path));
  std::vector<v1::TrajectoryWaypoint> waypoints;
  std::string line;
  for (int number = 1; std::getline(lines, line); ++number) {
    if (line.empty()) continue;
    std::vector<double> values;
    std::istringstream fields(line);
    std::string field;
    bool numeric = true;
    while (std::getline(fields, field, ',')) {
      char* end = nullptr;
      values.push_back(std::strtod(field.c_str(), &end));
      numeric = numeric && end != field.c_str() && *end == '\0';
    }
    if (!numeric) {
      if (number == 1) continue;  // header
      throw std::runtime_error(path + ":" + std::to_string(number) + ": '" + line +
                               "' is not a row of numbers t,q1..qn");
    }
    if (values.size() < 2) {
      throw std::runtime_error(path + ":" + std::to_string(number) + ": '" + line +
                               "' needs a time and at least one joint position");
    }
    v1::TrajectoryWaypoint& w = waypoints.emplace_back();
    w.set_t_s(values[0]);
    for (std::size_t j = 1; j < values.size(); ++j) w.add_joint_positions_rad(values[j]);
  }
  return waypoints;
}

}  // namespace

int main(int argc, char** argv) try {
  const Options options = parse(argc, argv);
  v1::CheckTrajectoryRequest request;
  request.set_robot(options.robot);
  for (v1::TrajectoryWaypoint& w : read_waypoints(options.csv)) *request.add_waypoints() = w;
  for (const std::string& region : options.regions) request.add_regions(region);
  request.set_resolution(options.resolution);
  request.set_detail(v1::TRAJECTORY_DETAIL_SUMMARY);

  safetymap::ClientOptions client_options;
  client_options.deadline_s = 60;
  if (const char* token = std::getenv("SAFETYMAP_TOKEN")) client_options.token = token;
  if (!options.tls_ca.empty())
    client_options.channel.tls_root_certs_pem = read_file(options.tls_ca);
  safetymap::Client client(options.server, client_options);
  const v1::CheckTrajectoryResponse reply = client.check_trajectory(request);

  std::printf("trajectory: %d waypoints, %d samples checked (resolution %d)\n",
              request.waypoints_size(), reply.checked_samples(), options.resolution);
  for (const v1::CheckedPoint& point : reply.points()) {
    std::string regions;
    for (const std::string& r : point.regions()) regions += (regions.empty() ? "" : ", ") + r;
    std::printf("point %s: regions %s\n", point.name().c_str(), regions.c_str());
  }
  std::printf("velocity scaling factor (ISO/TS 15066): %.17g\n", reply.iso_scaling());
  if (reply.has_limiting()) {
    const v1::SpeedLimitLocation& at = reply.limiting();
    std::printf(
        "binding at t = %.6g s (segment %d, step %d): %s on %s, %.6g m/s where %.6g m/s "
        "is permitted\n",
        at.t_s(), at.segment(), at.step(), at.point().c_str(), at.region().c_str(), at.speed_mps(),
        at.permitted_mps());
  }
  std::printf("joint velocity scaling factor: %.17g\n", reply.joint_scaling());
  if (reply.has_retimed()) {
    std::printf("retimed: %.6g s added, max ratio %.6g after %d check(s), %s\n",
                reply.retimed().added_time_s(), reply.retimed().max_ratio(),
                reply.retimed().passes(),
                reply.retimed().converged() ? "converged" : "NOT converged");
  }
  for (const std::string& warning : reply.warnings()) std::printf("note: %s\n", warning.c_str());
  return 0;
} catch (const std::exception& error) {  // safetymap::ClientError: "CODE: the server's message"
  std::fprintf(stderr, "check_trajectory: %s\n", error.what());
  return 1;
}
