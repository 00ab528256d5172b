// CheckTrajectory against the real safetymapd and the CLI's check-trajectory, local and remote:
// the reply equals the engine's run in-process; the retimed trajectory's speeds recomputed by
// finite differences of forward kinematics at its own time stamps stay within their permitted
// speeds; the path is unchanged; every bad input is named.
#include <gmock/gmock.h>
#include <google/protobuf/util/message_differencer.h>

#include <cmath>
#include <fstream>
#include <sstream>

#include "core/kinematics/kinematics.hpp"
#include "engine/trajectory.hpp"
#include "rpc/convert.hpp"
#include "rpc/convert_trajectory.hpp"
#include "server_harness.hpp"
#include "tests/support/cli_run.hpp"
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
  EXPECT_EQ(scaled.retimed().added_time_s(), 0.0);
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

}  // namespace
}  // namespace safetymap::testing
