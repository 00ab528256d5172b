#include "cli/trajectory_command.hpp"

#include <cmath>
#include <fstream>
#include <limits>
#include <ostream>
#include <sstream>
#include <stdexcept>

#include "cli/flags/shared_flags.hpp"
#include "cli/result_json.hpp"
#include "cli/text_table.hpp"
#include "core/common/error.hpp"
#include "export/csv_json.hpp"
#include "export/svg.hpp"
#include "rpc/convert_trajectory.hpp"

namespace safetymap::client {
namespace {

constexpr int kDefaultGrid = 1000;  // --grid

std::vector<std::string> split_commas(const std::string& line) {
  std::vector<std::string> out;
  std::stringstream in(line);
  std::string cell;
  while (std::getline(in, cell, ',')) {
    const auto first = cell.find_first_not_of(" \t\r");
    const auto last = cell.find_last_not_of(" \t\r");
    out.push_back(first == std::string::npos ? "" : cell.substr(first, last - first + 1));
  }
  if (!line.empty() && line.back() == ',') out.emplace_back();
  return out;
}

// The columns of the header t,q1..qn[,qd1..qdn]: n, and whether velocities are given.
std::pair<int, bool> header_columns(const std::vector<std::string>& header,
                                    const std::string& where) {
  if (header.empty() || header[0] != "t") {
    throw UsageError(where + ": the header must start with t (then q1,...,qn)");
  }
  int n = 0;
  while (1 + n < static_cast<int>(header.size()) &&
         header[1 + static_cast<std::size_t>(n)] == "q" + std::to_string(n + 1)) {
    ++n;
  }
  if (n == 0) throw UsageError(where + ": the header needs q1,...,qn after t");
  const std::size_t rest = header.size() - 1 - static_cast<std::size_t>(n);
  if (rest == 0) return {n, false};
  for (int i = 0; i < n; ++i) {
    const std::size_t c = 1 + static_cast<std::size_t>(n + i);
    if (rest != static_cast<std::size_t>(n) || header[c] != "qd" + std::to_string(i + 1)) {
      throw UsageError(where + ": column " + std::to_string(1 + n + i + 1) + " is '" +
                       (c < header.size() ? header[c] : std::string()) + "'; after t,q1,...,q" +
                       std::to_string(n) + " only qd1,...,qd" + std::to_string(n) + " may follow");
    }
  }
  return {n, true};
}

std::string number(double v, bool exact) {
  return table_number(v, exact);
}

std::string binding_name(pb::BindingLimit b) {
  return b == pb::BINDING_LIMIT_PRESSURE ? "pressure" : "force";
}

void write_retimed_csv(const std::string& path, const pb::RetimedTrajectory& retimed) {
  std::ofstream file(path, std::ios::binary);
  if (!file) throw UsageError("--out: cannot write '" + path + "'");
  const int n = retimed.waypoints(0).joint_positions_rad_size();
  const bool given = retimed.waypoints(0).joint_velocities_radps_size() > 0;
  std::vector<std::string> header = {"t"};
  for (int i = 1; i <= n; ++i) header.push_back("q" + std::to_string(i));
  if (given) {
    for (int i = 1; i <= n; ++i) header.push_back("qd" + std::to_string(i));
  }
  // Plain LF lines, like the input format (not the RFC 4180 records of the --csv tables).
  auto line = [&](const std::vector<std::string>& cells) {
    for (std::size_t i = 0; i < cells.size(); ++i) file << (i ? "," : "") << cells[i];
    file << "\n";
  };
  line(header);
  for (const pb::TrajectoryWaypoint& w : retimed.waypoints()) {
    std::vector<std::string> cells = {format_number(w.t_s())};
    for (double q : w.joint_positions_rad()) cells.push_back(format_number(q));
    for (double qd : w.joint_velocities_radps()) cells.push_back(format_number(qd));
    line(cells);
  }
  if (!file.flush()) throw UsageError("--out: cannot write '" + path + "'");
}

// The reply's checked points after the tip, the points of interest and the leading point are
// the links' (named LINK:POINT): their link, else "".
std::string link_of_point(const Args& args, const pb::CheckTrajectoryResponse& reply, int p) {
  const std::optional<Payload> payload = payload_from(args);
  const int own =
      1 + static_cast<int>(points_from(args).size()) + (payload && payload->shape ? 1 : 0);
  if (p < own || p >= reply.points_size()) return {};
  const std::string& name = reply.points(p).name();
  return name.substr(0, name.find(':'));
}

void write_plot(const std::string& path, const Args& args, const std::string& robot_name,
                const pb::CheckTrajectoryResponse& reply) {
  exporting::TrajectoryPlot plot;
  plot.title = "Trajectory speeds, " + robot_name;
  std::ostringstream subtitle;
  subtitle << "ISO/TS 15066 velocity scaling " << number(reply.iso_scaling(), false);
  if (reply.has_limiting()) {
    subtitle << ", limited by " << reply.limiting().point() << " on " << reply.limiting().region()
             << " at " << number(reply.limiting().t_s(), false) << " s";
  }
  plot.subtitle = subtitle.str();
  for (int p = 0; p < reply.points_size(); ++p) {
    exporting::SpeedCurve curve;
    curve.point = reply.points(p).name();
    curve.link = link_of_point(args, reply, p);
    for (int r = 0; r < reply.points(p).regions_size(); ++r) {
      curve.regions += (r ? ", " : "") + reply.points(p).regions(r);
    }
    for (const pb::TrajectorySample& s : reply.samples()) {
      const pb::PointSpeed& speed = s.points(p);
      curve.t_s.push_back(s.t_s());
      curve.speed_mps.push_back(speed.speed_mps());
      curve.permitted_mps.push_back(speed.has_permitted_mps()
                                        ? speed.permitted_mps()
                                        : std::numeric_limits<double>::quiet_NaN());
    }
    plot.points.push_back(std::move(curve));
  }
  std::ofstream file(path, std::ios::binary);
  if (!file) throw UsageError("--plot: cannot write '" + path + "'");
  file << exporting::trajectory_svg(plot);
  if (!file.flush()) throw UsageError("--plot: cannot write '" + path + "'");
}

std::string limit_name(const pb::LimitingStretch& l) {
  switch (l.limit()) {
    case pb::TIME_OPTIMAL_LIMIT_JOINT_VELOCITY:
      return "joint velocity of " + l.joint();
    case pb::TIME_OPTIMAL_LIMIT_JOINT_ACCELERATION:
      return "joint acceleration of " + l.joint();
    default:
      return l.point() + " on " + l.region();
  }
}

void write_timed_csv(const std::string& path, const pb::TimeOptimalTrajectory& timed) {
  std::ofstream file(path, std::ios::binary);
  if (!file) throw UsageError("--out: cannot write '" + path + "'");
  const int n = timed.samples_size() > 0 ? timed.samples(0).joint_positions_rad_size() : 0;
  file << "t";
  for (const char* column : {"q", "qd", "qdd"}) {
    for (int i = 1; i <= n; ++i) file << "," << column << i;
  }
  file << "\n";
  for (const pb::TimedSample& s : timed.samples()) {
    file << format_number(s.t_s());
    for (double v : s.joint_positions_rad()) file << "," << format_number(v);
    for (double v : s.joint_velocities_radps()) file << "," << format_number(v);
    for (double v : s.joint_accelerations_radps2()) file << "," << format_number(v);
    file << "\n";
  }
  if (!file.flush()) throw UsageError("--out: cannot write '" + path + "'");
}

// The timing's two panels from the reply's grid (its bounds: the request's grid_bounds).
void write_time_optimal_plot(const std::string& path, const Args& args,
                             const std::string& robot_name,
                             const pb::CheckTrajectoryResponse& reply) {
  const pb::TimeOptimalTrajectory& t = reply.time_optimal();
  const double nan = std::numeric_limits<double>::quiet_NaN();
  exporting::TimeOptimalPlot plot;
  plot.title = "Time-optimal timing, " + robot_name;
  plot.subtitle =
      "duration " + number(t.duration_s(), false) + " s on " + std::to_string(t.grid_size() - 1) +
      " grid intervals; verified ISO/TS 15066 ratio " + number(t.verified_max_ratio(), false) +
      ", joint velocity " + number(t.verified_joint_velocity_ratio(), false) +
      ", joint acceleration " + number(t.verified_joint_acceleration_ratio(), false);
  for (int p = 0; p < reply.points_size(); ++p) {
    exporting::TimingCurve curve;
    curve.point = reply.points(p).name();
    curve.link = link_of_point(args, reply, p);
    for (int r = 0; r < reply.points(p).regions_size(); ++r) {
      curve.regions += (r ? ", " : "") + reply.points(p).regions(r);
    }
    plot.points.push_back(std::move(curve));
  }
  for (const pb::TimeOptimalGridPoint& g : t.grid()) {
    if (g.points_size() != reply.points_size()) {
      throw InvalidInput("--plot: the reply's grid has no bounds for its points");
    }
    plot.s.push_back(g.s());
    plot.t_s.push_back(g.t_s());
    plot.sdot.push_back(g.sdot());
    plot.joint_sdot_bound.push_back(g.has_joint_velocity_sdot_max() ? g.joint_velocity_sdot_max()
                                                                    : nan);
    for (int p = 0; p < g.points_size(); ++p) {
      const pb::GridPointSpeed& speed = g.points(p);
      exporting::TimingCurve& curve = plot.points[static_cast<std::size_t>(p)];
      curve.speed_mps.push_back(g.sdot() * speed.speed_per_sdot_mps());
      curve.permitted_mps.push_back(speed.has_permitted_mps() ? speed.permitted_mps() : nan);
      curve.sdot_bound.push_back(
          speed.has_permitted_mps() ? speed.permitted_mps() / speed.speed_per_sdot_mps() : nan);
    }
  }
  std::ofstream file(path, std::ios::binary);
  if (!file) throw UsageError("--plot: cannot write '" + path + "'");
  file << exporting::time_optimal_svg(plot);
  if (!file.flush()) throw UsageError("--plot: cannot write '" + path + "'");
}

void print_time_optimal(const Args& args, const std::string& robot_name,
                        const pb::CheckTrajectoryResponse& reply, std::ostream& out) {
  const pb::TimeOptimalTrajectory& t = reply.time_optimal();
  if (args.has("out")) write_timed_csv(args.required("out"), t);
  if (args.has("plot")) write_time_optimal_plot(args.required("plot"), args, robot_name, reply);
  const OutputFormat format = output_format_from(args);
  if (format.json) {
    out << proto_json(reply) << "\n";
    return;
  }
  const bool exact = format.csv;
  if (!format.csv) {
    out << "time-optimal duration " << number(t.duration_s(), false) << " s (" << t.grid_size() - 1
        << " grid intervals, " << t.passes() << " solves"
        << (t.converged() ? "" : ", NOT within every limit") << ")\n"
        << "verified at 8x the grid: ISO/TS 15066 ratio " << number(t.verified_max_ratio(), false)
        << ", joint velocity ratio " << number(t.verified_joint_velocity_ratio(), false)
        << ", joint acceleration ratio " << number(t.verified_joint_acceleration_ratio(), false)
        << "\n"
        << t.samples_size() << " samples\n\n";
  }
  TextTable table({"t_begin_s", "t_end_s", "s_begin", "s_end", "limited_by"});
  for (const pb::LimitingStretch& l : t.limiting()) {
    table.row({number(l.t_begin_s(), exact), number(l.t_end_s(), exact), number(l.s_begin(), exact),
               number(l.s_end(), exact), limit_name(l)});
  }
  table.print(out, format.csv);
}

}  // namespace

void set_timing_from(const Args& args, pb::CheckTrajectoryRequest* request) {
  if (!args.has("time-optimal")) {
    for (const char* flag : {"grid", "period", "acceleration-limit", "acceleration-limits"}) {
      if (args.has(flag)) throw UsageError(std::string("--") + flag + " needs --time-optimal");
    }
    return;
  }
  if (args.has("plot")) request->set_grid_bounds(true);
  request->set_timing(pb::TRAJECTORY_TIMING_TIME_OPTIMAL);
  request->set_grid_points(
      args.integer<int>("grid", 2, engine::kMaxTimeOptimalGrid).value_or(kDefaultGrid));
  if (const std::optional<double> period = args.number("period")) {
    request->set_output_period_s(*period);
  }
  for (const std::string& entry : args.all("acceleration-limit")) {
    const auto equals = entry.find('=');
    if (equals == std::string::npos || equals == 0) {
      throw UsageError("--acceleration-limit: '" + entry + "' must be JOINT=VALUE");
    }
    pb::JointAccelerationLimit* limit = request->add_acceleration_limits();
    limit->set_joint(entry.substr(0, equals));
    limit->set_limit_radps2(
        parse_number(entry.substr(equals + 1), "--acceleration-limit " + entry));
  }
  if (args.has("acceleration-limits")) {
    const Eigen::VectorXd limits =
        parse_numbers(args.required("acceleration-limits"), "--acceleration-limits");
    request->mutable_joint_acceleration_limits_radps2()->Add(limits.data(),
                                                             limits.data() + limits.size());
  }
}

void time_optimal_reply(const Model& model, Workspace& ws, const pb::CheckTrajectoryRequest& timing,
                        const engine::TrajectoryRequest& trajectory,
                        pb::CheckTrajectoryResponse* reply) {
  const std::vector<std::string> joint_names = model.joint_names();
  const VecX robot_limits = model.acceleration_limits();
  const engine::TimeOptimalRequest request =
      rpc::time_optimal_from_proto(timing, trajectory, joint_names, &robot_limits);
  rpc::to_proto(engine::time_optimal_trajectory(model, ws, request), joint_names, reply,
                timing.grid_bounds());
}

const std::vector<FlagSpec>& trajectory_flags() {
  static const std::vector<FlagSpec> flags = concat(
      {
          {"trajectory", true, false,
           "CSV file with the header t,q1,...,qn (optionally ,qd1,...,qdn): one waypoint per line "
           "(required)"},
          {"resolution", true, false, "samples checked between two waypoints (default 10)"},
          {"every-sample", false, false, "list every checked sample (default: the waypoints)"},
          {"region", true, true,
           "ISO/TS 15066 body region of the tip, the leading point and every point (at least one)"},
          {"contact", true, false, "transient (default) or quasi_static"},
          {"out", true, false, "write the retimed trajectory to this CSV file (same columns)"},
          {"plot", true, false,
           "draw speed against permitted speed per point (SVG file); with --time-optimal, "
           "and s-dot against each of its bounds"},
          {"time-optimal", false, false,
           "the fastest safe timing of the spline through the waypoints, rest to rest, under "
           "joint velocity, joint acceleration and ISO/TS 15066 limits; --out writes it sampled "
           "(t,q1..qn,qd1..qdn,qdd1..qddn)"},
          {"grid", true, false, "--time-optimal: grid intervals (default 1000)"},
          {"period", true, false, "--time-optimal: output sample period in s (default 0.001)"},
          {"acceleration-limit", true, true,
           "--time-optimal: JOINT=VALUE, the joint's acceleration limit (rad/s^2 or m/s^2)"},
          {"acceleration-limits", true, false,
           "--time-optimal: a1,...,an, every joint's acceleration limit in the robot's order"},
      },
      payload_flags());
  return flags;
}

engine::TrajectoryRequest trajectory_request_from(const Args& args, int dof) {
  engine::TrajectoryRequest request;
  const std::string path = args.required("trajectory");
  std::istringstream file(read_flag_file(path, "--trajectory"));
  std::string line;
  int number_of_line = 0;
  int n = 0;
  bool given = false;
  while (std::getline(file, line)) {
    ++number_of_line;
    if (line.find_first_not_of(" \t\r") == std::string::npos || line[0] == '#') continue;
    const std::string where = path + " line " + std::to_string(number_of_line);
    const std::vector<std::string> cells = split_commas(line);
    if (n == 0) {
      std::tie(n, given) = header_columns(cells, where);
      if (dof > 0 && n != dof) {
        throw UsageError(where + ": the header has q1,...,q" + std::to_string(n) +
                         " but the robot has " + std::to_string(dof) + " joints");
      }
      continue;
    }
    const std::size_t columns = 1 + static_cast<std::size_t>(given ? 2 * n : n);
    if (cells.size() != columns) {
      throw UsageError(where + ": " + std::to_string(cells.size()) + " values, the header has " +
                       std::to_string(columns) + " columns");
    }
    engine::TrajectoryWaypoint w;
    w.t_s = parse_number(cells[0], where + ", column t");
    w.q.resize(n);
    for (int i = 0; i < n; ++i) {
      w.q[i] = parse_number(cells[1 + static_cast<std::size_t>(i)],
                            where + ", column q" + std::to_string(i + 1));
    }
    if (given) {
      VecX qd(n);
      for (int i = 0; i < n; ++i) {
        qd[i] = parse_number(cells[1 + static_cast<std::size_t>(n + i)],
                             where + ", column qd" + std::to_string(i + 1));
      }
      w.qd = qd;
    }
    request.waypoints.push_back(std::move(w));
  }
  if (n == 0) throw UsageError("--trajectory: '" + path + "' has no header t,q1,...,qn");
  request.resolution =
      args.integer<int>("resolution", 0, engine::kMaxTrajectoryResolution).value_or(10);
  request.payload = payload_from(args);
  for (PointOfInterest& p : points_from(args)) request.points.push_back({std::move(p), {}});
  request.iso = IsoOptions{args.all("region"), contact_from(args)};
  return request;
}

pb::TrajectoryDetail trajectory_detail_from(const Args& args) {
  return args.has("every-sample") || args.has("plot") ? pb::TRAJECTORY_DETAIL_EVERY_SAMPLE
                                                      : pb::TRAJECTORY_DETAIL_WAYPOINTS;
}

void print_trajectory(const Args& args, const std::string& robot_name,
                      const pb::CheckTrajectoryResponse& reply, std::ostream& out,
                      std::ostream& err) {
  for (const std::string& w : reply.warnings()) err << "note: " << w << "\n";
  if (reply.has_time_optimal()) {
    print_time_optimal(args, robot_name, reply, out);
    return;
  }
  if (args.has("out")) {
    if (!reply.has_retimed()) {
      throw UsageError(
          "--out: no retimed trajectory: a point moves against a region that "
          "permits no contact, which no retiming helps");
    }
    write_retimed_csv(args.required("out"), reply.retimed());
  }
  if (args.has("plot")) write_plot(args.required("plot"), args, robot_name, reply);
  const OutputFormat format = output_format_from(args);
  if (format.json) {
    out << proto_json_plain_enums(reply) << "\n";
    return;
  }
  const bool exact = format.csv;
  if (!format.csv) {
    out << "ISO/TS 15066 velocity scaling " << number(reply.iso_scaling(), false)
        << " (largest speed / permitted speed " << number(reply.max_ratio(), false) << ")\n";
    if (reply.has_limiting()) {
      const pb::SpeedLimitLocation& l = reply.limiting();
      out << "  limited by " << l.point() << " on " << l.region()
          << " at t = " << number(l.t_s(), false) << " s (segment " << l.segment() << ", step "
          << l.step() << "): " << number(l.speed_mps(), false) << " m/s against "
          << number(l.permitted_mps(), false) << " m/s (" << binding_name(l.binding())
          << " limit)\n";
    } else {
      out << "  nothing moves\n";
    }
    const pb::JointLimitLocation& j = reply.joint_limiting();
    out << "joint velocity scaling " << number(reply.joint_scaling(), false) << " (" << j.joint()
        << " at t = " << number(j.t_s(), false) << " s, " << number(j.ratio(), false)
        << " of its limit)\n";
    if (reply.segments_over_joint_limits_size() > 0) {
      out << "  the input exceeds a joint velocity limit in segments";
      for (int k : reply.segments_over_joint_limits()) out << " " << k;
      out << "\n";
    }
    out << "re-checked between samples (" << reply.verified_samples()
        << " samples): ISO/TS 15066 ratio " << number(reply.verified_max_ratio(), false)
        << ", joint velocity ratio " << number(reply.verified_joint_velocity_ratio(), false)
        << "\n";
    if (reply.has_retimed()) {
      const pb::RetimedTrajectory& r = reply.retimed();
      out << "retimed: " << number(r.added_time_s(), false) << " s added, largest ratio "
          << number(r.max_ratio(), false) << (r.converged() ? "" : " (NOT within every limit)")
          << "\n";
      out << "  re-checked between samples: ISO/TS 15066 ratio "
          << number(r.verified_max_ratio(), false) << ", joint velocity ratio "
          << number(r.verified_joint_velocity_ratio(), false)
          << (r.holds_between_samples() ? "" : " (NOT within every limit between samples)") << "\n";
    } else {
      out << "retimed: none (a point moves against a region that permits no contact)\n";
    }
    out << reply.checked_samples() << " samples checked\n\n";
  }
  TextTable table({"t_s", "segment", "step", "point", "speed_mps", "permitted_mps", "ratio",
                   "region", "binding"});
  for (const pb::TrajectorySample& s : reply.samples()) {
    for (int p = 0; p < s.points_size(); ++p) {
      const pb::PointSpeed& speed = s.points(p);
      const bool moves = speed.has_permitted_mps();
      table.row({number(s.t_s(), exact), std::to_string(s.segment()), std::to_string(s.step()),
                 reply.points(p).name(), number(speed.speed_mps(), exact),
                 moves ? number(speed.permitted_mps(), exact) : "no motion",
                 number(speed.ratio(), exact), moves ? speed.region() : "",
                 moves ? binding_name(speed.binding()) : ""});
    }
  }
  table.print(out, format.csv);
}

}  // namespace safetymap::client
