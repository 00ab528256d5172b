// CheckTrajectory against the real safetymapd and the CLI's check-trajectory, local and remote:
// the reply equals the engine's run in-process; the retimed trajectory's speeds recomputed by
// finite differences of forward kinematics at its own time stamps stay within their permitted
// speeds; the path is unchanged; every bad input is named. A large check stops at its deadline,
// grows the server by no more than it reserves, and runs under the per-caller cap of heavy calls.
#include <gmock/gmock.h>
#include <google/protobuf/util/message_differencer.h>

#include <cmath>
#include <fstream>
#include <future>
#include <iostream>
#include <regex>
#include <sstream>
#include <thread>

#include "core/kinematics/kinematics.hpp"
#include "engine/trajectory.hpp"
#include "metrics_scrape.hpp"
#include "proc_memory.hpp"
#include "rpc/convert.hpp"
#include "rpc/convert_trajectory.hpp"
#include "server_harness.hpp"
#include "tests/support/cli_run.hpp"
#include "tests/support/sanitized_build.hpp"
#include "tests/support/shipped_robots.hpp"

namespace safetymap::testing {
namespace {

using ::testing::HasSubstr;

class TrajectoryRpc : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new TempDir();
    server_ = new ServerProcess(*dir_, dir_->file("trajectory.db"), {"--max-points", "4"});
  }
  static void TearDownTestSuite() {
    delete server_;
    delete dir_;
  }
  std::unique_ptr<pb::SafetyMap::Stub> stub_ = server_->stub();
  static TempDir* dir_;
  static ServerProcess* server_;
};
TempDir* TrajectoryRpc::dir_ = nullptr;
ServerProcess* TrajectoryRpc::server_ = nullptr;

// A PUMA 560 trajectory that exceeds the chest's permitted speed in its fast segments and stands
// still at its end; the paper's payload as a box, a tool point with a palm contact.
engine::TrajectoryRequest puma_request() {
  engine::TrajectoryRequest r;
  const double qs[5][6] = {{0.0, 0.3, -0.5, 0.0, 0.4, 0.0},
                           {0.1, 0.35, -0.55, 0.1, 0.4, 0.1},
                           {0.9, 0.6, -0.9, 0.5, 0.2, 0.4},
                           {1.5, 0.8, -1.2, 0.9, -0.1, 0.8},
                           {1.5, 0.8, -1.2, 0.9, -0.1, 0.8}};
  const double ts[5] = {0.0, 1.0, 1.6, 2.0, 4.0};
  for (int k = 0; k < 5; ++k) {
    r.waypoints.push_back({ts[k], Eigen::Map<const VecX>(qs[k], 6), std::nullopt});
  }
  r.payload = paper_payload("ignored");
  BoxShape box;
  box.centre_m = Vec3(0.0, 0.0, 0.05);
  box.half_extents_m = Vec3(0.05, 0.04, 0.06);
  r.payload->shape = PayloadShape{box};
  r.points.push_back(
      {PointOfInterest{"tool", Vec3(0.0, 0.0, 0.15), PressureContact{"palm_dominant", 2.0}}, {}});
  r.iso = IsoOptions{{"chest", "abdomen"}, ContactType::kTransient};
  r.resolution = 6;
  return r;
}

pb::CheckTrajectoryRequest message_of(const engine::TrajectoryRequest& r,
                                      pb::TrajectoryDetail detail) {
  pb::CheckTrajectoryRequest out;
  rpc::to_proto(r, &out);
  out.set_robot("puma560");
  out.set_detail(detail);
  return out;
}

// The reply the server must give: the engine in-process, converted by the server's conversion.
pb::CheckTrajectoryResponse reference(const engine::TrajectoryRequest& r,
                                      pb::TrajectoryDetail detail) {
  const Model& puma = shipped_model("puma560");
  pb::CheckTrajectoryResponse out;
  if (r.payload) {
    for (const std::string& w : validate_payload(*r.payload)) out.add_warnings(w);
  }
  Workspace ws(puma);
  const engine::TrajectoryCheck check = engine::check_trajectory(puma, ws, r);
  rpc::to_proto(check, engine::retime_trajectory(puma, ws, r, check), detail, puma.joint_names(),
                &out);
  return out;
}

grpc::Status check(pb::SafetyMap::Stub& stub, const pb::CheckTrajectoryRequest& request,
                   pb::CheckTrajectoryResponse& reply) {
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(60));
  return stub.CheckTrajectory(&context, request, &reply);
}

// Forward kinematics of a point on the tip body, base axes.
Vec3 point_position(const Model& model, const VecX& q, const Vec3& p_EP) {
  Workspace ws(model);
  forward_kinematics(model, ws, q);
  return ws.X_WE.p + ws.X_WE.R * p_EP;
}

std::string notes_of(const std::string& err) {
  std::istringstream in(err);
  std::string line, out;
  while (std::getline(in, line)) {
    if (line.rfind("note: ", 0) == 0) out += line + "\n";
  }
  return out;
}

void expect_status(const grpc::Status& status, grpc::StatusCode code, const std::string& text) {
  EXPECT_EQ(status.error_code(), code) << status.error_message();
  EXPECT_THAT(status.error_message(), HasSubstr(text));
}

// A long PUMA 560 trajectory: `waypoints` waypoints on a smooth path within the joint limits,
// `resolution` samples between each two, puma_request()'s payload, regions and `points` tool
// points (64 waypoints of each detail at most: a small reply).
engine::TrajectoryRequest long_request(int waypoints, int resolution, int points) {
  const Model& puma = shipped_model("puma560");
  const VecX lower = puma.lower_limits(), upper = puma.upper_limits();
  engine::TrajectoryRequest r = puma_request();
  r.waypoints.clear();
  for (int k = 0; k < waypoints; ++k) {
    VecX q(puma.dof());
    for (int i = 0; i < puma.dof(); ++i) {
      q[i] = 0.5 * (lower[i] + upper[i]) +
             0.3 * 0.5 * (upper[i] - lower[i]) * std::sin(0.01 * k + 0.7 * i);
    }
    r.waypoints.push_back({0.02 * k, q, std::nullopt});
  }
  r.points.clear();
  for (int p = 0; p < points; ++p) {
    r.points.push_back({PointOfInterest{"tool" + std::to_string(p), Vec3(0.0, 0.01 * p, 0.15),
                                        PressureContact{"palm_dominant", 2.0}},
                        {}});
  }
  r.resolution = resolution;
  return r;
}

// The server's log line of the call with `request_id` (waited for: it comes when the handler
// returns), or "" after 60 s.
std::string logged_call(const ServerProcess& server, const std::string& request_id) {
  const std::regex line("[^\\n]*method=CheckTrajectory[^\\n]*request_id=" + request_id + "\\b");
  const auto until = Clock::now() + std::chrono::seconds(60);
  while (Clock::now() < until) {
    const std::string log = server.log();
    std::smatch m;
    if (std::regex_search(log, m, line)) return m.str();
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  return "";
}

// The largest check (200 000 samples, 18 points each) with a 0.3 s deadline: the client sees
// DEADLINE_EXCEEDED, and the server's handler stops soon after (its log line, written when the
// handler returns, says so; the check alone takes over 5 s on this machine). The bound on the
// server's latency is as loose as Resources.CancelledAndExpiredHeavyCallsStopPromptly's.
TEST(TrajectoryDeadline, LargeCheckStopsAtItsDeadline) {
  TempDir dir;
  ServerProcess server(dir, dir.file("deadline.db"), {"--max-points", "16"});
  auto stub = server.stub();
  const pb::CheckTrajectoryRequest request =
      message_of(long_request(2001, 98, 16), pb::TRAJECTORY_DETAIL_SUMMARY);
  auto c = context(0.3);
  c->AddMetadata("x-request-id", "trajectory-deadline");
  pb::CheckTrajectoryResponse reply;
  EXPECT_EQ(stub->CheckTrajectory(c.get(), request, &reply).error_code(),
            grpc::StatusCode::DEADLINE_EXCEEDED);
  const std::string line = logged_call(server, "trajectory-deadline");
  ASSERT_THAT(line, HasSubstr("status=DEADLINE_EXCEEDED")) << server.log();
  std::smatch m;
  ASSERT_TRUE(std::regex_search(line, m, std::regex("latency_ms=([0-9.]+)"))) << line;
  std::cout << "server-side latency of a 0.3 s deadline: " << m[1] << " ms\n";
  EXPECT_LT(std::stod(m[1]), 300 + 3000);
}

TEST_F(TrajectoryRpc, ReplyEqualsTheEngineBitForBit) {
  for (pb::TrajectoryDetail detail :
       {pb::TRAJECTORY_DETAIL_UNSPECIFIED, pb::TRAJECTORY_DETAIL_EVERY_SAMPLE,
        pb::TRAJECTORY_DETAIL_SUMMARY}) {
    SCOPED_TRACE(detail);
    const engine::TrajectoryRequest r = puma_request();
    pb::CheckTrajectoryResponse reply;
    ASSERT_TRUE(check(*stub_, message_of(r, detail), reply).ok());
    const pb::CheckTrajectoryResponse want = reference(r, detail);
    std::string diff;
    google::protobuf::util::MessageDifferencer differencer;
    differencer.ReportDifferencesToString(&diff);
    EXPECT_TRUE(differencer.Compare(reply, want)) << diff;
    EXPECT_EQ(reply.checked_samples(), 4 * 8);
    EXPECT_GT(reply.max_ratio(), 1.0) << "the trajectory must exceed a limit";
    EXPECT_EQ(reply.points_size(), 3);  // tip, tool, leading
    EXPECT_EQ(reply.points(2).name(), "leading");
  }
}

// The largest ratios at 8 sub-samples per checked interval, by brute force in-process: the
// one-state speed limit at q interpolated linearly and qd constant per segment.
std::pair<double, double> recheck_by_brute_force(const engine::TrajectoryRequest& r) {
  const Model& puma = shipped_model("puma560");
  const engine::SpeedLimitPlan plan = engine::plan_speed_limit(puma, r);
  Workspace ws(puma);
  engine::StateSpeedLimit state;
  double iso = 0.0, joint = 0.0;
  const int steps = 8 * (r.resolution + 1);
  for (std::size_t k = 0; k + 1 < r.waypoints.size(); ++k) {
    const engine::TrajectoryWaypoint& a = r.waypoints[k];
    const engine::TrajectoryWaypoint& b = r.waypoints[k + 1];
    for (int j = 0; j <= steps; ++j) {
      const double s = static_cast<double>(j) / steps;
      engine::speed_limit_at(puma, ws, r, plan, (1.0 - s) * a.q + s * b.q,
                             (b.q - a.q) / (b.t_s - a.t_s), state);
      iso = std::max(iso, state.max_ratio);
      joint = std::max(joint, state.sample.joint_velocity_ratio);
    }
  }
  return {iso, joint};
}

TEST_F(TrajectoryRpc, VerifiedRatiosBetweenSamplesEqualABruteForceRecheck) {
  engine::TrajectoryRequest r = puma_request();
  r.resolution = 0;  // only the waypoints are checked: the peaks fall between them
  pb::CheckTrajectoryResponse reply;
  ASSERT_TRUE(check(*stub_, message_of(r, pb::TRAJECTORY_DETAIL_SUMMARY), reply).ok());
  const auto [iso, joint] = recheck_by_brute_force(r);
  EXPECT_NEAR(reply.verified_max_ratio(), iso, 1e-12 * iso);
  EXPECT_NEAR(reply.verified_joint_velocity_ratio(), joint, 1e-12 * joint);
  EXPECT_EQ(reply.verified_samples(), 4 * 9);
  EXPECT_GT(reply.verified_max_ratio(), reply.max_ratio()) << "a peak between the waypoints";
  EXPECT_GE(reply.verified_joint_velocity_ratio(), reply.joint_velocity_ratio());

  // The retimed trajectory, re-checked the same way: it holds only where its ratio says so, and
  // the warning gives the figure.
  ASSERT_TRUE(reply.has_retimed());
  const pb::RetimedTrajectory& retimed = reply.retimed();
  engine::TrajectoryRequest again = r;
  for (std::size_t k = 0; k < again.waypoints.size(); ++k) {
    again.waypoints[k] = rpc::from_proto(retimed.waypoints(static_cast<int>(k)));
  }
  const auto [retimed_iso, retimed_joint] = recheck_by_brute_force(again);
  EXPECT_NEAR(retimed.verified_max_ratio(), retimed_iso, 1e-12 * retimed_iso);
  EXPECT_NEAR(retimed.verified_joint_velocity_ratio(), retimed_joint, 1e-12 * retimed_joint);
  EXPECT_TRUE(retimed.converged()) << "within every limit at the checked samples";
  EXPECT_GT(retimed.verified_max_ratio(), 1.0 + 1e-9) << "but not between them";
  EXPECT_FALSE(retimed.holds_between_samples());
  EXPECT_THAT(reply.warnings(),
              ::testing::Contains(HasSubstr(
                  "exceeds a limit between its checked samples: re-checked at 8 sub-samples per "
                  "checked interval, ISO/TS 15066 ratio " +
                  format_number(retimed.verified_max_ratio()))));

  // At resolution 6 the retimed trajectory holds between its samples too: no warning.
  pb::CheckTrajectoryResponse fine;
  ASSERT_TRUE(check(*stub_, message_of(puma_request(), pb::TRAJECTORY_DETAIL_SUMMARY), fine).ok());
  EXPECT_GE(fine.verified_max_ratio(), fine.max_ratio());
  EXPECT_EQ(fine.retimed().holds_between_samples(),
            std::max(fine.retimed().verified_max_ratio(),
                     fine.retimed().verified_joint_velocity_ratio()) <= 1.0 + 1e-9);
  EXPECT_EQ(fine.retimed().holds_between_samples(),
            std::none_of(fine.warnings().begin(), fine.warnings().end(), [](const std::string& w) {
              return w.find("exceeds a limit between") != std::string::npos;
            }));
}

TEST_F(TrajectoryRpc, RetimedSpeedsByFiniteDifferencesAreWithinTheirLimits) {
  const Model& puma = shipped_model("puma560");
  const engine::TrajectoryRequest r = puma_request();
  pb::CheckTrajectoryResponse first;
  ASSERT_TRUE(check(*stub_, message_of(r, pb::TRAJECTORY_DETAIL_SUMMARY), first).ok());
  ASSERT_TRUE(first.has_retimed());
  ASSERT_TRUE(first.retimed().converged());
  EXPECT_GT(first.retimed().added_time_s(), 0.0);
  // The path is unchanged: the same q at every waypoint, bit for bit; times increase.
  engine::TrajectoryRequest retimed = r;
  ASSERT_EQ(first.retimed().waypoints_size(), static_cast<int>(r.waypoints.size()));
  for (std::size_t k = 0; k < r.waypoints.size(); ++k) {
    const engine::TrajectoryWaypoint w =
        rpc::from_proto(first.retimed().waypoints(static_cast<int>(k)));
    EXPECT_EQ(w.q, r.waypoints[k].q) << k;
    if (k > 0) {
      EXPECT_GT(w.t_s, retimed.waypoints[k - 1].t_s) << k;
    }
    retimed.waypoints[k] = w;
  }
  // Checked again by the server, every sample, then recomputed here: the velocity of the
  // interpolated path at each sample by central differences of forward kinematics over the
  // retimed time stamps (h = 1e-6 of the segment; truncation and rounding about 1e-9 m/s
  // relative), against the server's permitted speed. Tolerance: 1e-9 relative on the ratio
  // plus the difference's error, 1e-7 relative.
  pb::CheckTrajectoryResponse again;
  ASSERT_TRUE(check(*stub_, message_of(retimed, pb::TRAJECTORY_DETAIL_EVERY_SAMPLE), again).ok());
  EXPECT_LE(again.max_ratio(), 1.0 + 1e-9);
  int compared = 0;
  for (const pb::TrajectorySample& s : again.samples()) {
    const auto k = static_cast<std::size_t>(s.segment());
    const engine::TrajectoryWaypoint& a = retimed.waypoints[k];
    const engine::TrajectoryWaypoint& b = retimed.waypoints[k + 1];
    const double duration = b.t_s - a.t_s;
    const double fraction = static_cast<double>(s.step()) / (r.resolution + 1);
    const double h = 1e-6;
    auto q_at = [&](double f) { return VecX((1.0 - f) * a.q + f * b.q); };
    // The tip and the tool (the leading point moves on the payload: checked in the engine tests).
    const Vec3 points[2] = {Vec3::Zero(), r.points[0].point.p_EP};
    for (int p = 0; p < 2; ++p) {
      const Vec3 v = (point_position(puma, q_at(fraction + h), points[p]) -
                      point_position(puma, q_at(fraction - h), points[p])) /
                     (2 * h * duration);
      const pb::PointSpeed& speed = s.points(p);
      EXPECT_NEAR(v.norm(), speed.speed_mps(), 1e-7 * std::max(1.0, v.norm()));
      if (!speed.has_permitted_mps()) {
        EXPECT_LT(v.norm(), 1e-8);
        continue;
      }
      EXPECT_LE(v.norm(), speed.permitted_mps() * (1.0 + 1e-9) + 1e-7 * v.norm())
          << "segment " << s.segment() << " step " << s.step() << " point " << p;
      ++compared;
    }
  }
  EXPECT_GT(compared, 40);
}

TEST_F(TrajectoryRpc, UniformScalingIsTight) {
  engine::TrajectoryRequest r = puma_request();
  pb::CheckTrajectoryResponse reply;
  ASSERT_TRUE(check(*stub_, message_of(r, pb::TRAJECTORY_DETAIL_SUMMARY), reply).ok());
  const double s = reply.iso_scaling();
  ASSERT_LT(s, 1.0);
  // Every time stamp divided by s: every speed times s, the largest ratio exactly 1 (to 1e-12).
  for (engine::TrajectoryWaypoint& w : r.waypoints) w.t_s /= s;
  pb::CheckTrajectoryResponse scaled;
  ASSERT_TRUE(check(*stub_, message_of(r, pb::TRAJECTORY_DETAIL_SUMMARY), scaled).ok());
  EXPECT_NEAR(scaled.max_ratio(), 1.0, 1e-12);
  EXPECT_EQ(scaled.limiting().point(), reply.limiting().point());
  EXPECT_EQ(scaled.limiting().segment(), reply.limiting().segment());
  // Nothing to retime but rounding (the ratio lands within an ulp or so of 1).
  EXPECT_NEAR(scaled.retimed().added_time_s(), 0.0, 1e-12);
}

TEST_F(TrajectoryRpc, BadInputIsNamedByWaypointAndField) {
  const engine::TrajectoryRequest good = puma_request();
  auto status_of = [&](const pb::CheckTrajectoryRequest& request) {
    pb::CheckTrajectoryResponse reply;
    return check(*stub_, request, reply);
  };
  pb::CheckTrajectoryRequest m = message_of(good, pb::TRAJECTORY_DETAIL_SUMMARY);
  m.mutable_waypoints(2)->set_t_s(1.0);
  expect_status(status_of(m), grpc::StatusCode::INVALID_ARGUMENT,
                "waypoints[2].t_s = 1 is not after waypoints[1].t_s = 1");
  m = message_of(good, pb::TRAJECTORY_DETAIL_SUMMARY);
  m.mutable_waypoints(3)->mutable_joint_positions_rad()->RemoveLast();
  expect_status(status_of(m), grpc::StatusCode::INVALID_ARGUMENT,
                "waypoints[3].q has 5 values but the robot has 6 joints");
  m = message_of(good, pb::TRAJECTORY_DETAIL_SUMMARY);
  m.mutable_waypoints(1)->set_joint_positions_rad(1, 9.0);
  expect_status(status_of(m), grpc::StatusCode::INVALID_ARGUMENT, "waypoints[1].q[1]");
  m = message_of(good, pb::TRAJECTORY_DETAIL_SUMMARY);
  m.mutable_waypoints(0)->set_joint_positions_rad(2, std::nan(""));
  expect_status(status_of(m), grpc::StatusCode::INVALID_ARGUMENT,
                "waypoints[0].joint_positions_rad[2] = nan must be finite");
  m = message_of(good, pb::TRAJECTORY_DETAIL_SUMMARY);
  m.mutable_waypoints(4)->set_t_s(std::numeric_limits<double>::infinity());
  expect_status(status_of(m), grpc::StatusCode::INVALID_ARGUMENT,
                "waypoints[4].t_s = inf must be finite");
  m = message_of(good, pb::TRAJECTORY_DETAIL_SUMMARY);
  m.set_detail(static_cast<pb::TrajectoryDetail>(17));
  expect_status(status_of(m), grpc::StatusCode::INVALID_ARGUMENT, "detail: unknown value 17");
  m = message_of(good, pb::TRAJECTORY_DETAIL_SUMMARY);
  m.set_robot("no_such_robot");
  expect_status(status_of(m), grpc::StatusCode::NOT_FOUND, "no_such_robot");
  m = message_of(good, pb::TRAJECTORY_DETAIL_SUMMARY);
  for (int i = 0; i < 4; ++i) *m.add_points() = m.points(0);
  expect_status(status_of(m), grpc::StatusCode::RESOURCE_EXHAUSTED,
                "points: 5 given, more than the limit 4 (--max-points)");
  m = message_of(good, pb::TRAJECTORY_DETAIL_SUMMARY);
  m.set_resolution(1001);
  expect_status(status_of(m), grpc::StatusCode::INVALID_ARGUMENT,
                "resolution = 1001 must be between 0 and 1000");
}

TEST_F(TrajectoryRpc, CliRemoteEqualsLocalAndWritesTheRetimedTrajectoryAndThePlot) {
  const std::string csv = dir_->file("trajectory.csv");
  std::ofstream(csv) << "t,q1,q2,q3,q4,q5,q6\n"
                        "0,0,0.3,-0.5,0,0.4,0\n"
                        "# a comment line\n"
                        "1,0.1,0.35,-0.55,0.1,0.4,0.1\n"
                        "1.6,0.9,0.6,-0.9,0.5,0.2,0.4\n"
                        "2,1.5,0.8,-1.2,0.9,-0.1,0.8\n"
                        "4,1.5,0.8,-1.2,0.9,-0.1,0.8\n";
  const std::string flags =
      " --trajectory " + csv +
      " --region chest --resolution 4 --poi tool=0,0,0.15@palm_dominant:2"
      " --payload-mass 2 --payload-com 0.05,0.01,0.015"
      " --payload-inertia 0.02,0.03,0.04,0,0,0 --payload-box 0,0,0.05,0.05,0.04,0.06";
  const std::string local_flags = "local check-trajectory --urdf " +
                                  std::string(SAFETYMAP_SOURCE_DIR) + "/robots/puma560.urdf" +
                                  flags;
  const std::string remote_flags =
      "check-trajectory --server " + server_->address() + " --robot puma560" + flags;
  for (const std::string format : {" --json", " --csv", " --every-sample", ""}) {
    SCOPED_TRACE(format);
    const CliRun local = run_cli(local_flags + format);
    const CliRun remote = run_cli(remote_flags + format);
    ASSERT_EQ(local.status, 0) << local.err;
    ASSERT_EQ(remote.status, 0) << remote.err;
    EXPECT_EQ(local.out, remote.out);
    // The same notes; the local command adds the URDF's own warnings.
    EXPECT_EQ(notes_of(local.err), notes_of(remote.err));
    EXPECT_THAT(notes_of(remote.err), HasSubstr("note: payload.shape"));
  }
  const CliRun table = run_cli(remote_flags);
  EXPECT_THAT(table.out, HasSubstr("ISO/TS 15066 velocity scaling"));
  EXPECT_THAT(table.out, HasSubstr("limited by tip on chest"));
  EXPECT_THAT(table.out, HasSubstr("no motion"));  // the last segment stands still
  EXPECT_THAT(table.out,
              HasSubstr("re-checked between samples (164 samples): ISO/TS 15066 ratio "));
  EXPECT_THAT(table.out, HasSubstr("  re-checked between samples: ISO/TS 15066 ratio "));
  EXPECT_THAT(run_cli(remote_flags + " --json").out, HasSubstr("\"verified_max_ratio\":"));
  EXPECT_THAT(table.err, HasSubstr("note: joint velocities from the time stamps"));

  // --out: the retimed trajectory, same columns, the reply's time stamps exactly.
  const std::string out = dir_->file("retimed.csv");
  const std::string svg = dir_->file("speeds.svg");
  const CliRun written = run_cli(remote_flags + " --json --out " + out + " --plot " + svg);
  ASSERT_EQ(written.status, 0) << written.err;
  std::ifstream retimed(out);
  std::string line;
  std::getline(retimed, line);
  EXPECT_EQ(line, "t,q1,q2,q3,q4,q5,q6");
  std::vector<double> times;
  while (std::getline(retimed, line)) times.push_back(std::stod(line.substr(0, line.find(','))));
  ASSERT_EQ(times.size(), 5u);
  EXPECT_EQ(times[0], 0.0);
  EXPECT_GT(times[4], 4.0);
  // The retimed file read back is within every limit.
  const CliRun again = run_cli("check-trajectory --server " + server_->address() +
                               " --robot puma560 --trajectory " + out +
                               " --region chest --resolution 4 --poi tool=0,0,0.15@palm_dominant:2"
                               " --payload-mass 2 --payload-com 0.05,0.01,0.015"
                               " --payload-inertia 0.02,0.03,0.04,0,0,0"
                               " --payload-box 0,0,0.05,0.05,0.04,0.06");
  ASSERT_EQ(again.status, 0) << again.err;
  EXPECT_THAT(again.out, HasSubstr("ISO/TS 15066 velocity scaling 1 "));
  std::stringstream picture;
  picture << std::ifstream(svg).rdbuf();
  for (const char* point : {"tip", "tool", "leading"}) {
    EXPECT_THAT(picture.str(), HasSubstr(std::string("data-point=\"") + point + "\""));
  }
  EXPECT_THAT(picture.str(), ::testing::ContainsRegex("data-point=\"tip\" data-over=\"[1-9]"));
}

TEST_F(TrajectoryRpc, CliNamesTheFileLineAndColumn) {
  const std::string csv = dir_->file("bad.csv");
  const std::string base = "local check-trajectory --urdf " + std::string(SAFETYMAP_SOURCE_DIR) +
                           "/robots/puma560.urdf --region chest --trajectory " + csv;
  std::ofstream(csv) << "t,q1,q2,q3,q4,q5\n0,0,0,0,0,0\n";
  CliRun r = run_cli(base);
  EXPECT_NE(r.status, 0);
  EXPECT_THAT(r.err,
              HasSubstr(csv + " line 1: the header has q1,...,q5 but the robot has 6 joints"));
  std::ofstream(csv) << "t,q1,q2,q3,q4,q5,q6\n0,0,0.3,-0.5,0,0.4,0\n1,0,0.3,x,0,0.4,0\n";
  r = run_cli(base);
  EXPECT_NE(r.status, 0);
  EXPECT_THAT(r.err, HasSubstr(csv + " line 3, column q3"));
  std::ofstream(csv) << "time,q1\n";
  r = run_cli(base);
  EXPECT_THAT(r.err, HasSubstr(csv + " line 1: the header must start with t"));
  std::ofstream(csv) << "t,q1,q2,q3,q4,q5,q6\n0,0,0.3,-0.5,0,0.4,0\n0,0,0.3,-0.5,0,0.4,0\n";
  r = run_cli(base);
  EXPECT_THAT(r.err, HasSubstr("waypoints[1].t_s = 0 is not after waypoints[0].t_s = 0"));
}

// "12.3 MiB" (admission's format) in bytes.
double bytes_of(const std::string& figure, const std::string& unit) {
  const double value = std::stod(figure);
  for (const auto& [name, scale] : {std::pair{"bytes", 1.0}, std::pair{"KiB", 1024.0},
                                    std::pair{"MiB", 1048576.0}, std::pair{"GiB", 1073741824.0}}) {
    if (unit == name) return value * scale;
  }
  ADD_FAILURE() << "unit " << unit;
  return 0;
}

// A large check grows the server by no more than it reserves: the reservation as a server with a
// small budget names it when it refuses the call, the growth as another server's peak resident
// memory over its resident memory before the call.
TEST(TrajectoryMemory, TheReservationBoundsTheGrowth) {
  // 100 000 samples (4 000 under AddressSanitizer, whose bound below is loose anyway; the check
  // and its re-check at 8x the samples then take about 15 s there).
  const int waypoints = kAddressSanitizedBuild ? 401 : 10001;
  const int samples = 10 * (waypoints - 1);
  const pb::CheckTrajectoryRequest request =
      message_of(long_request(waypoints, 8, 4), pb::TRAJECTORY_DETAIL_SUMMARY);
  TempDir dir;
  double reserved = 0;
  {
    ServerProcess small(
        dir, dir.file("small.db"),
        {"--max-memory", std::to_string(512 << 20), "--map-cache-bytes", std::to_string(256 << 20),
         "--max-caller-memory", std::to_string(kAddressSanitizedBuild ? 2 << 20 : 16 << 20)});
    auto stub = small.stub();
    pb::CheckTrajectoryResponse reply;
    const grpc::Status refused = check(*stub, request, reply);
    EXPECT_EQ(refused.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED)
        << refused.error_message();
    std::smatch m;
    const std::string message = refused.error_message();
    ASSERT_TRUE(std::regex_search(message, m,
                                  std::regex("CheckTrajectory \\(" + std::to_string(samples) +
                                             " samples x 6 points\\) "
                                             "needs up to ([0-9.]+) (bytes|KiB|MiB|GiB)")))
        << message;
    reserved = bytes_of(m[1], m[2]) + 2.0 * static_cast<double>(request.ByteSizeLong());
  }
  ServerProcess server(dir, dir.file("large.db"));
  auto stub = server.stub();
  pb::CheckTrajectoryResponse reply;
  {  // the robot's model is loaded by a small call first: it is cached, outside the call's share
    pb::CheckTrajectoryResponse small_reply;
    ASSERT_TRUE(
        check(*stub, message_of(puma_request(), pb::TRAJECTORY_DETAIL_SUMMARY), small_reply).ok());
  }
  const std::size_t before = proc_bytes(server.pid(), "VmRSS");
  const grpc::Status status = check(*stub, request, reply);
  ASSERT_TRUE(status.ok()) << status.error_message();
  EXPECT_EQ(reply.checked_samples(), samples);
  const std::size_t peak = proc_bytes(server.pid(), "VmHWM");
  const double growth = static_cast<double>(peak) - static_cast<double>(before);
  std::cout << "CheckTrajectory of " << samples << " samples x 6 points: reserved "
            << reserved / 1048576 << " MiB, grew " << growth / 1048576 << " MiB\n";
  // AddressSanitizer adds its redzones to every block and keeps freed ones in quarantine.
  EXPECT_LE(growth, kAddressSanitizedBuild ? 3 * reserved + 512.0 * 1048576 : reserved);
}

// CheckTrajectory runs on the heavy pool under the per-caller cap of heavy calls: with
// --max-heavy-calls-per-caller 1 and --max-queue-per-caller 1, a caller's second call waits
// while its first runs, and its third is refused; another caller's call is answered meanwhile.
TEST(TrajectoryHeavyCalls, OneCallersCallsOverItsCapAreRefused) {
  TempDir dir;
  ServerProcess server(dir, dir.file("heavy.db"),
                       {"--max-heavy-calls-per-caller", "1", "--max-queue-per-caller", "1",
                        "--metrics-listen", "127.0.0.1:0"});
  const int metrics = metrics_port(server.log());
  auto stub = server.stub();  // one connection: one caller, tokens being off
  const pb::CheckTrajectoryRequest heavy =
      message_of(long_request(2001, 98, 4), pb::TRAJECTORY_DETAIL_SUMMARY);
  const auto wait_for = [&](const std::string& metric, double wanted) {
    const auto until = Clock::now() + std::chrono::seconds(30);
    double now = -1;
    while ((now = value(scrape(metrics), metric)) != wanted && Clock::now() < until) {
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    return now;
  };
  std::vector<std::unique_ptr<grpc::ClientContext>> contexts;
  std::vector<std::future<grpc::Status>> calls;
  for (int k = 0; k < 2; ++k) {
    contexts.push_back(context(120));
    calls.push_back(std::async(std::launch::async, [&stub, &heavy, c = contexts.back().get()] {
      pb::CheckTrajectoryResponse reply;
      return stub->CheckTrajectory(c, heavy, &reply);
    }));
    EXPECT_EQ(wait_for(k == 0 ? "safetymap_pool_running_calls{pool=\"heavy\"}"
                              : "safetymap_pool_queued_calls{pool=\"heavy\"}",
                       1),
              1);
  }
  pb::CheckTrajectoryResponse reply;
  const grpc::Status third = check(*stub, heavy, reply);
  EXPECT_EQ(third.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << third.error_message();
  EXPECT_THAT(third.error_message(), HasSubstr("--max-queue-per-caller"));
  // Another caller (its own connection) is answered while the first caller's calls hold.
  grpc::ChannelArguments arguments;
  arguments.SetInt(GRPC_ARG_USE_LOCAL_SUBCHANNEL_POOL, 1);
  auto other = pb::SafetyMap::NewStub(
      grpc::CreateCustomChannel(server.address(), grpc::InsecureChannelCredentials(), arguments));
  const grpc::Status answered =
      check(*other, message_of(puma_request(), pb::TRAJECTORY_DETAIL_SUMMARY), reply);
  EXPECT_TRUE(answered.ok()) << answered.error_message();
  // The other caller's job leaves the pool just after its reply is sent: then only the first
  // caller's first call runs.
  EXPECT_EQ(wait_for("safetymap_pool_running_calls{pool=\"heavy\"}", 1), 1);
  for (auto& c : contexts) c->TryCancel();
  for (auto& call : calls) EXPECT_EQ(call.get().error_code(), grpc::StatusCode::CANCELLED);
}

}  // namespace
}  // namespace safetymap::testing
