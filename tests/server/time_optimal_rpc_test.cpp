// CheckTrajectory in TIME_OPTIMAL mode against the real safetymapd and the CLI's
// check-trajectory --time-optimal, local and remote: the reply equals the engine's run
// in-process on one thread, bit for bit (the daemon uses 3); the server's limits
// (--max-trajectory-grid,
// --max-trajectory-output-samples) and every missing or bad acceleration limit are named; local
// and remote print the same bytes, and --out writes the sampled trajectory.
#include <gmock/gmock.h>
#include <google/protobuf/util/message_differencer.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <regex>
#include <sstream>
#include <thread>

#include "core/common/json.hpp"
#include "engine/time_optimal.hpp"
#include "proc_memory.hpp"
#include "rpc/convert_trajectory.hpp"
#include "server_harness.hpp"
#include "tests/support/cli_run.hpp"
#include "tests/support/sanitized_build.hpp"
#include "tests/support/shipped_robots.hpp"

namespace safetymap::testing {
namespace {

using ::testing::HasSubstr;

class TimeOptimalRpc : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new TempDir();
    server_ = new ServerProcess(*dir_, dir_->file("time_optimal.db"),
                                {"--max-trajectory-grid", "500", "--max-trajectory-output-samples",
                                 "5000", "--trajectory-threads", "3"});
  }
  static void TearDownTestSuite() {
    delete server_;
    delete dir_;
  }
  std::unique_ptr<pb::SafetyMap::Stub> stub_ = server_->stub();
  static TempDir* dir_;
  static ServerProcess* server_;
};
TempDir* TimeOptimalRpc::dir_ = nullptr;
ServerProcess* TimeOptimalRpc::server_ = nullptr;

// A smooth PUMA 560 path with the paper's payload as a box and a tool point, on the chest.
engine::TrajectoryRequest puma_path() {
  engine::TrajectoryRequest r;
  const double qs[4][6] = {{0.0, 0.3, -0.5, 0.0, 0.4, 0.0},
                           {0.3, 0.4, -0.6, 0.2, 0.4, 0.1},
                           {0.9, 0.6, -0.9, 0.5, 0.2, 0.4},
                           {1.5, 0.8, -1.2, 0.9, -0.1, 0.8}};
  const double ts[4] = {0.0, 0.6, 1.2, 2.0};
  for (int k = 0; k < 4; ++k) {
    r.waypoints.push_back({ts[k], Eigen::Map<const VecX>(qs[k], 6), std::nullopt});
  }
  r.payload = paper_payload("ignored");
  BoxShape box;
  box.centre_m = Vec3(0.0, 0.0, 0.05);
  box.half_extents_m = Vec3(0.05, 0.04, 0.06);
  r.payload->shape = PayloadShape{box};
  r.points.push_back({PointOfInterest{"tool", Vec3(0.0, 0.0, 0.15)}, {}});
  r.iso = IsoOptions{{"chest"}, ContactType::kTransient};
  return r;
}

pb::CheckTrajectoryRequest time_optimal_message(int grid) {
  pb::CheckTrajectoryRequest out;
  rpc::to_proto(puma_path(), &out);
  out.set_robot("puma560");
  out.set_timing(pb::TRAJECTORY_TIMING_TIME_OPTIMAL);
  out.set_grid_points(grid);
  out.set_output_period_s(0.01);
  pb::JointAccelerationLimit* first = out.add_acceleration_limits();
  first->set_joint("joint1");
  first->set_limit_radps2(3.0);
  out.set_acceleration_limit_all_radps2(4.0);
  return out;
}

grpc::Status check(pb::SafetyMap::Stub& stub, const pb::CheckTrajectoryRequest& request,
                   pb::CheckTrajectoryResponse& reply) {
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(60));
  return stub.CheckTrajectory(&context, request, &reply);
}

void expect_status(const grpc::Status& status, grpc::StatusCode code, const std::string& text) {
  EXPECT_EQ(status.error_code(), code) << status.error_message();
  EXPECT_EQ(status.error_message(), text);
}

TEST_F(TimeOptimalRpc, ReplyEqualsTheEngineBitForBit) {
  const pb::CheckTrajectoryRequest request = time_optimal_message(300);
  pb::CheckTrajectoryResponse reply;
  const grpc::Status status = check(*stub_, request, reply);
  ASSERT_TRUE(status.ok()) << status.error_message();

  const Model& puma = shipped_model("puma560");
  const engine::TrajectoryRequest path = puma_path();
  pb::CheckTrajectoryResponse expected;
  for (const std::string& w : validate_payload(*path.payload)) expected.add_warnings(w);
  const engine::TimeOptimalRequest timing =
      rpc::time_optimal_from_proto(request, path, puma.joint_names());
  EXPECT_EQ(timing.acceleration_limits, (VecX(6) << 3.0, 4.0, 4.0, 4.0, 4.0, 4.0).finished());
  // The daemon evaluates the 2 401 states on 3 threads (--trajectory-threads 3), this on one.
  ASSERT_EQ(engine::state_threads(3, 300 * engine::kVerificationFactor + 1), 3);
  engine::TimeOptimalRequest one_thread = timing;
  one_thread.threads = 1;
  Workspace ws(puma);
  rpc::to_proto(engine::time_optimal_trajectory(puma, ws, one_thread), puma.joint_names(),
                &expected);
  EXPECT_TRUE(google::protobuf::util::MessageDifferencer::Equals(reply, expected))
      << reply.ShortDebugString().substr(0, 2000);

  const pb::TimeOptimalTrajectory& t = reply.time_optimal();
  EXPECT_TRUE(t.converged());
  EXPECT_LE(t.verified_max_ratio(), 1.0 + engine::kVerificationTolerance);
  EXPECT_LE(t.verified_joint_velocity_ratio(), 1.0 + engine::kVerificationTolerance);
  EXPECT_LE(t.verified_joint_acceleration_ratio(), 1.0 + engine::kVerificationTolerance);
  EXPECT_EQ(t.grid_size(), 301);
  ASSERT_GT(t.samples_size(), 2);
  EXPECT_EQ(t.samples(t.samples_size() - 1).t_s(), t.duration_s());
  EXPECT_EQ(t.samples(1).t_s(), 0.01);
  EXPECT_EQ(t.samples(0).joint_accelerations_radps2_size(), 6);
  ASSERT_GT(t.limiting_size(), 0);
  EXPECT_EQ(reply.points(0).name(), "tip");
  EXPECT_EQ(reply.samples_size(), 0);  // no linear check in this mode
}

TEST_F(TimeOptimalRpc, EveryBadInputIsNamed) {
  auto status_of = [&](const pb::CheckTrajectoryRequest& m) {
    pb::CheckTrajectoryResponse reply;
    return check(*stub_, m, reply);
  };
  pb::CheckTrajectoryRequest m = time_optimal_message(100);
  m.set_acceleration_limit_all_radps2(0.0);
  expect_status(status_of(m), grpc::StatusCode::INVALID_ARGUMENT,
                "acceleration_limits: TIME_OPTIMAL needs an acceleration limit for every joint; "
                "none for 'joint2', 'joint3', 'joint4', 'joint5', 'joint6' (give "
                "acceleration_limits or acceleration_limit_all_radps2 in the request, or "
                "register the robot with acceleration_limit_radps2 in its joint overrides: "
                "register --acceleration-limit JOINT=VALUE)");
  m = time_optimal_message(100);
  m.mutable_acceleration_limits(0)->set_joint("elbow");
  expect_status(status_of(m), grpc::StatusCode::INVALID_ARGUMENT,
                "acceleration_limits[0].joint = 'elbow' is not a joint of the robot");
  m = time_optimal_message(100);
  m.mutable_acceleration_limits(0)->set_limit_radps2(-1.0);
  expect_status(
      status_of(m), grpc::StatusCode::INVALID_ARGUMENT,
      "acceleration_limits[0].limit_radps2 = -1 for joint 'joint1' must be positive and finite");
  m = time_optimal_message(100);
  m.add_joint_acceleration_limits_radps2(1.0);
  expect_status(status_of(m), grpc::StatusCode::INVALID_ARGUMENT,
                "joint_acceleration_limits_radps2 has 1 values but the robot has 6 joints");
  m = time_optimal_message(1);
  expect_status(status_of(m), grpc::StatusCode::INVALID_ARGUMENT,
                "grid_points = 1 must be between 2 and 200000");
  m = time_optimal_message(600);
  expect_status(status_of(m), grpc::StatusCode::RESOURCE_EXHAUSTED,
                "grid_points: 600 given, more than the limit 500 (--max-trajectory-grid)");
  m = time_optimal_message(100);
  m.set_output_period_s(1e-4);
  const grpc::Status samples = status_of(m);
  EXPECT_EQ(samples.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(samples.error_message(), HasSubstr("samples; at most 5000 are returned (raise "
                                                 "output_period_s)"));
  m = time_optimal_message(100);
  m.clear_regions();
  m.add_regions("skull_forehead");
  expect_status(status_of(m), grpc::StatusCode::INVALID_ARGUMENT,
                "point 'tip' moves at s = 0 s towards region 'skull_forehead', which permits no "
                "contact of this type: no timing of the path is safe");
}

TEST_F(TimeOptimalRpc, CliRemoteEqualsLocalAndWritesTheSampledTrajectory) {
  const std::string csv = dir_->file("path.csv");
  std::ofstream(csv) << "t,q1,q2,q3,q4,q5,q6\n"
                        "0,0,0.3,-0.5,0,0.4,0\n"
                        "0.6,0.3,0.4,-0.6,0.2,0.4,0.1\n"
                        "1.2,0.9,0.6,-0.9,0.5,0.2,0.4\n"
                        "2,1.5,0.8,-1.2,0.9,-0.1,0.8\n";
  const std::string flags = " --trajectory " + csv +
                            " --region chest --poi tool=0,0,0.15 --time-optimal --grid 200"
                            " --period 0.01 --acceleration-limits 3,4,4,4,4,4";
  const std::string local_flags = "local check-trajectory --urdf " +
                                  std::string(SAFETYMAP_SOURCE_DIR) + "/robots/puma560.urdf" +
                                  flags;
  const std::string remote_flags =
      "check-trajectory --server " + server_->address() + " --robot puma560" + flags;
  for (const std::string format : {" --json", " --csv", ""}) {
    SCOPED_TRACE(format);
    const CliRun local = run_cli(local_flags + format);
    const CliRun remote = run_cli(remote_flags + format);
    ASSERT_EQ(local.status, 0) << local.err;
    ASSERT_EQ(remote.status, 0) << remote.err;
    EXPECT_EQ(local.out, remote.out);
  }
  const CliRun table = run_cli(remote_flags);
  EXPECT_THAT(table.out, HasSubstr("time-optimal duration "));
  EXPECT_THAT(table.out, HasSubstr("verified at 8x the grid: ISO/TS 15066 ratio "));
  EXPECT_THAT(table.err, HasSubstr("note: path: the not-a-knot cubic spline"));
  const CliRun json = run_cli(remote_flags + " --json");
  EXPECT_THAT(json.out, HasSubstr("\"duration_s\""));
  EXPECT_THAT(json.out, HasSubstr("\"verified_joint_acceleration_ratio\""));

  // By name, the same limits: the same output.
  const CliRun named = run_cli("check-trajectory --server " + server_->address() +
                               " --robot puma560 --trajectory " + csv +
                               " --region chest --poi tool=0,0,0.15 --time-optimal --grid 200"
                               " --period 0.01 --acceleration-limit joint1=3"
                               " --acceleration-limit joint2=4 --acceleration-limit joint3=4"
                               " --acceleration-limit joint4=4 --acceleration-limit joint5=4"
                               " --acceleration-limit joint6=4");
  ASSERT_EQ(named.status, 0) << named.err;
  EXPECT_EQ(named.out, table.out);

  const std::string out = dir_->file("timed.csv");
  const CliRun written = run_cli(remote_flags + " --out " + out);
  ASSERT_EQ(written.status, 0) << written.err;
  std::ifstream timed(out);
  std::string line;
  std::getline(timed, line);
  EXPECT_EQ(line, "t,q1,q2,q3,q4,q5,q6,qd1,qd2,qd3,qd4,qd5,qd6,qdd1,qdd2,qdd3,qdd4,qdd5,qdd6");
  std::vector<std::string> rows;
  while (std::getline(timed, line)) rows.push_back(line);
  ASSERT_GT(rows.size(), 2u);
  EXPECT_EQ(rows[0].substr(0, 2), "0,");
  EXPECT_EQ(std::count(rows.back().begin(), rows.back().end(), ','), 18);

  const CliRun misuse =
      run_cli("check-trajectory --server " + server_->address() + " --robot puma560 --trajectory " +
              csv + " --region chest --grid 200");
  EXPECT_NE(misuse.status, 0);
  EXPECT_THAT(misuse.err, HasSubstr("--grid needs --time-optimal"));
  const CliRun missing = run_cli(local_flags.substr(0, local_flags.find(" --acceleration")));
  EXPECT_NE(missing.status, 0);
  EXPECT_THAT(missing.err, HasSubstr("none for 'joint1', 'joint2', 'joint3', 'joint4', "
                                     "'joint5', 'joint6'"));
}

const std::string kPumaUrdf = std::string(SAFETYMAP_SOURCE_DIR) + "/robots/puma560.urdf";

// --acceleration-limit JOINT=VALUE for each of `limits`, joint1 first.
std::string acceleration_flags(const std::vector<double>& limits) {
  std::string out;
  for (std::size_t j = 0; j < limits.size(); ++j) {
    out += " --acceleration-limit joint" + std::to_string(j + 1) + "=" + format_number(limits[j]);
  }
  return out;
}

pb::GetRobotResponse get_robot(pb::SafetyMap::Stub& stub, const std::string& name) {
  grpc::ClientContext context;
  pb::GetRobotRequest request;
  request.set_robot(name);
  pb::GetRobotResponse response;
  const grpc::Status status = stub.GetRobot(&context, request, &response);
  EXPECT_TRUE(status.ok()) << name << ": " << status.error_message();
  return response;
}

// Acceleration limits registered with the robot (`register --acceleration-limit`) are stored
// with it, returned by GetRobot and shown by `robots --robot` as `local inspect --joints` shows
// them; a TIME_OPTIMAL check that gives none for a joint uses the robot's, bit for bit the reply
// of the same limits given per request, and limits given per request replace the robot's.
TEST_F(TimeOptimalRpc, RobotAccelerationLimitsAreUsedWhereTheRequestGivesNone) {
  const std::vector<double> limits = {3.0, 4.0, 4.0, 4.0, 4.0, 2.5};
  const CliRun registered = run_cli("register --server " + server_->address() + " --urdf " +
                                    kPumaUrdf + " --name puma_accel" + acceleration_flags(limits));
  ASSERT_EQ(registered.status, 0) << registered.err;

  const pb::GetRobotResponse robot = get_robot(*stub_, "puma_accel");
  ASSERT_EQ(robot.robot().joints_size(), 6);
  ASSERT_EQ(robot.robot().overrides_size(), 6);
  for (int j = 0; j < 6; ++j) {
    EXPECT_EQ(robot.robot().joints(j).acceleration_limit_radps2(), limits[j]);
    EXPECT_EQ(robot.robot().overrides(j).joint(), "joint" + std::to_string(j + 1));
    EXPECT_EQ(robot.robot().overrides(j).acceleration_limit_radps2(), limits[j]);
    EXPECT_FALSE(robot.robot().overrides(j).has_velocity_limit_radps());
  }
  // The content hash covers the overrides: another robot than the shipped puma560, and the
  // same limits registered again are the same robot.
  const pb::GetRobotResponse shipped = get_robot(*stub_, "puma560");
  EXPECT_EQ(shipped.robot().joints(0).acceleration_limit_radps2(), 0.0);
  EXPECT_NE(robot.robot().content_hash(), shipped.robot().content_hash());
  const CliRun again = run_cli("register --server " + server_->address() + " --urdf " + kPumaUrdf +
                               " --name puma_accel" + acceleration_flags(limits));
  ASSERT_EQ(again.status, 0) << again.err;
  EXPECT_THAT(again.out,
              HasSubstr("robot " + std::to_string(robot.robot().id()) + " 'puma_accel'"));

  // `robots --robot` and `local inspect --joints` print the same joint table.
  const CliRun shown = run_cli("robots --server " + server_->address() + " --robot puma_accel");
  ASSERT_EQ(shown.status, 0) << shown.err;
  const CliRun local =
      run_cli("local inspect --urdf " + kPumaUrdf + " --joints" + acceleration_flags(limits));
  ASSERT_EQ(local.status, 0) << local.err;
  EXPECT_THAT(local.out, HasSubstr("acceleration_limit_radps2"));
  EXPECT_EQ(shown.out.substr(shown.out.find('\n') + 1), local.out);
  const CliRun csv = run_cli("robots --server " + server_->address() + " --robot puma_accel --csv");
  EXPECT_THAT(csv.out, HasSubstr("armature_kgm2,acceleration_limit_radps2\r\n"));
  EXPECT_THAT(csv.out, HasSubstr(",0,2.5\r\n"));  // joint6: armature 0, acceleration limit 2.5

  auto reply_of = [&](const pb::CheckTrajectoryRequest& request) {
    pb::CheckTrajectoryResponse reply;
    const grpc::Status status = check(*stub_, request, reply);
    EXPECT_TRUE(status.ok()) << status.error_message();
    return reply;
  };
  auto equal = [](const pb::CheckTrajectoryResponse& a, const pb::CheckTrajectoryResponse& b) {
    return google::protobuf::util::MessageDifferencer::Equals(a, b);
  };
  pb::CheckTrajectoryRequest by_robot = time_optimal_message(300);
  by_robot.set_robot("puma_accel");
  by_robot.clear_acceleration_limits();
  by_robot.set_acceleration_limit_all_radps2(0.0);
  pb::CheckTrajectoryRequest per_request = time_optimal_message(300);
  per_request.clear_acceleration_limits();
  per_request.set_acceleration_limit_all_radps2(0.0);
  per_request.mutable_joint_acceleration_limits_radps2()->Add(limits.begin(), limits.end());
  const pb::CheckTrajectoryResponse robot_reply = reply_of(by_robot);
  ASSERT_TRUE(robot_reply.has_time_optimal());
  EXPECT_TRUE(equal(robot_reply, reply_of(per_request)));

  // A joint's own limit in the request replaces the robot's for that joint only...
  pb::JointAccelerationLimit* own = by_robot.add_acceleration_limits();
  own->set_joint("joint6");
  own->set_limit_radps2(1.0);
  per_request.set_joint_acceleration_limits_radps2(5, 1.0);
  const pb::CheckTrajectoryResponse slower = reply_of(by_robot);
  EXPECT_TRUE(equal(slower, reply_of(per_request)));
  EXPECT_FALSE(equal(slower, robot_reply));
  // ... and acceleration_limit_all_radps2 every joint without its own.
  by_robot.clear_acceleration_limits();
  by_robot.set_acceleration_limit_all_radps2(2.0);
  per_request.clear_joint_acceleration_limits_radps2();
  per_request.set_acceleration_limit_all_radps2(2.0);
  EXPECT_TRUE(equal(reply_of(by_robot), reply_of(per_request)));

  // The CLI: remote without limits prints what local prints with them given per request.
  const std::string path = dir_->file("accel_path.csv");
  std::ofstream(path) << "t,q1,q2,q3,q4,q5,q6\n"
                         "0,0,0.3,-0.5,0,0.4,0\n"
                         "0.6,0.3,0.4,-0.6,0.2,0.4,0.1\n"
                         "1.2,0.9,0.6,-0.9,0.5,0.2,0.4\n"
                         "2,1.5,0.8,-1.2,0.9,-0.1,0.8\n";
  const std::string flags = " --trajectory " + path +
                            " --region chest --poi tool=0,0,0.15 --time-optimal --grid 200"
                            " --period 0.01";
  for (const std::string format : {" --json", ""}) {
    SCOPED_TRACE(format);
    const CliRun remote = run_cli("check-trajectory --server " + server_->address() +
                                  " --robot puma_accel" + flags + format);
    const CliRun local_check = run_cli("local check-trajectory --urdf " + kPumaUrdf + flags +
                                       " --acceleration-limits 3,4,4,4,4,2.5" + format);
    ASSERT_EQ(remote.status, 0) << remote.err;
    ASSERT_EQ(local_check.status, 0) << local_check.err;
    EXPECT_EQ(remote.out, local_check.out);
  }

  // A robot with limits for some joints: a request without the others names them.
  const CliRun partial =
      run_cli("register --server " + server_->address() + " --urdf " + kPumaUrdf +
              " --name puma_partial" + acceleration_flags({3.0, 4.0, 4.0}));
  ASSERT_EQ(partial.status, 0) << partial.err;
  by_robot.set_robot("puma_partial");
  by_robot.set_acceleration_limit_all_radps2(0.0);
  pb::CheckTrajectoryResponse refused;
  expect_status(check(*stub_, by_robot, refused), grpc::StatusCode::INVALID_ARGUMENT,
                "acceleration_limits: TIME_OPTIMAL needs an acceleration limit for every joint; "
                "none for 'joint4', 'joint5', 'joint6' (give acceleration_limits or "
                "acceleration_limit_all_radps2 in the request, or register the robot with "
                "acceleration_limit_radps2 in its joint overrides: register "
                "--acceleration-limit JOINT=VALUE)");
}

// `local build-map --db` stores the robot's acceleration limits with it, as `register` does: a
// server on that database returns them.
TEST(RobotAccelerationLimits, LocalRegistrationStoresThem) {
  TempDir dir;
  const std::string urdf = dir.file("puma_local.urdf");
  std::filesystem::copy_file(kPumaUrdf, urdf);
  const std::string db = dir.file("local.db");
  const CliRun built =
      run_cli("local build-map --urdf " + urdf + " --samples 100 --no-progress --db " + db +
              acceleration_flags({3.0, 4.0, 4.0, 4.0, 4.0, 2.5}));
  ASSERT_EQ(built.status, 0) << built.err;
  ServerProcess server(dir, db);
  auto stub = server.stub();
  const pb::GetRobotResponse robot = get_robot(*stub, "puma_local");
  ASSERT_EQ(robot.robot().joints_size(), 6);
  EXPECT_EQ(robot.robot().joints(0).acceleration_limit_radps2(), 3.0);
  EXPECT_EQ(robot.robot().joints(5).acceleration_limit_radps2(), 2.5);
  EXPECT_EQ(robot.robot().overrides(5).acceleration_limit_radps2(), 2.5);
}

// Bad acceleration limits at registration name the joint, the value and the flag or field,
// remote, local and over the API.
TEST_F(TimeOptimalRpc, BadRobotAccelerationLimitsAreNamed) {
  const std::string remote =
      "register --server " + server_->address() + " --urdf " + kPumaUrdf + " --name bad_accel";
  const std::string local = "local inspect --urdf " + kPumaUrdf + " --joints";
  const std::string bound =
      " must be positive, finite and at most 1e+09 (--acceleration-limit joint2=VALUE, "
      "acceleration_limit_radps2 of the API's joint overrides)";
  for (const std::string value : {"-1", "0", "nan", "inf", "2e9"}) {
    SCOPED_TRACE(value);
    const std::string flag = " --acceleration-limit joint2=" + value;
    const std::string text = format_number(std::stod(value));
    for (const std::string& command : {remote, local}) {
      const CliRun r = run_cli(command + flag);
      EXPECT_NE(r.status, 0);
      // The server refuses every double that is not finite by its field before anything else.
      const bool finite = std::isfinite(std::stod(value));
      EXPECT_THAT(r.err,
                  HasSubstr(command == remote && !finite
                                ? "INVALID_ARGUMENT: overrides[0].acceleration_limit_radps2 "
                                  "= " +
                                      text + " must be finite"
                                : "joint 'joint2': acceleration limit override " + text + bound));
    }
  }
  for (const std::string& command : {remote, local}) {
    CliRun r = run_cli(command + " --acceleration-limit elbow=3");
    EXPECT_NE(r.status, 0);
    EXPECT_THAT(r.err, HasSubstr("override for joint 'elbow' names no movable joint of the "
                                 "chain; joints: 'joint1', "));
    r = run_cli(command + " --acceleration-limit flange_joint=3");
    EXPECT_NE(r.status, 0);
    EXPECT_THAT(r.err, HasSubstr("override for joint 'flange_joint' names no movable joint of "
                                 "the chain (it is a fixed joint); joints: 'joint1', "));
    r = run_cli(command + " --acceleration-limit joint2");
    EXPECT_NE(r.status, 0);
    EXPECT_THAT(r.err, HasSubstr("--acceleration-limit: 'joint2' must be JOINT=VALUE"));
    r = run_cli(command + " --acceleration-limit joint2=fast");
    EXPECT_NE(r.status, 0);
    EXPECT_THAT(r.err, HasSubstr("--acceleration-limit: 'fast' is not a number"));
  }
  pb::RegisterRobotRequest request;
  request.set_name("bad_accel");
  std::ifstream file(kPumaUrdf);
  request.set_urdf(std::string(std::istreambuf_iterator<char>(file), {}));
  pb::JointOverride* o = request.add_overrides();
  o->set_joint("joint3");
  o->set_acceleration_limit_radps2(-2.0);
  grpc::ClientContext context;
  pb::RegisterRobotResponse response;
  expect_status(stub_->RegisterRobot(&context, request, &response),
                grpc::StatusCode::INVALID_ARGUMENT,
                "joint 'joint3': acceleration limit override -2 must be positive, finite and at "
                "most 1e+09 (--acceleration-limit joint3=VALUE, acceleration_limit_radps2 of the "
                "API's joint overrides)");
  const CliRun misuse = run_cli(local + " --q 0,0,0,0,0,0");
  EXPECT_NE(misuse.status, 0);
  EXPECT_THAT(misuse.err, HasSubstr("--joints takes no --q"));
}

std::string read_file(const std::string& path) {
  std::stringstream text;
  text << std::ifstream(path).rdbuf();
  return text.str();
}

using Series = std::vector<std::pair<double, double>>;

// Every polyline's data-values by class and data-point ("" without), stretches concatenated.
std::map<std::pair<std::string, std::string>, Series> plotted(const std::string& svg) {
  std::map<std::pair<std::string, std::string>, Series> out;
  const std::regex polyline(
      "<polyline class=\"([a-z-]+)\"(?: data-point=\"([^\"]*)\")?[^>]*? data-values=\"([^\"]*)\"");
  for (auto it = std::sregex_iterator(svg.begin(), svg.end(), polyline);
       it != std::sregex_iterator(); ++it) {
    Series& series = out[{(*it)[1], (*it)[2]}];
    std::stringstream values((*it)[3]);
    std::string pair;
    while (values >> pair) {
      const auto comma = pair.find(',');
      series.emplace_back(std::strtod(pair.substr(0, comma).c_str(), nullptr),
                          std::strtod(pair.substr(comma + 1).c_str(), nullptr));
    }
  }
  return out;
}

double field(const Json& object, const char* key) {
  return object.contains(key) ? object[key].get<double>() : 0.0;  // proto3 JSON omits zeros
}

// --time-optimal --plot: an SVG that parses, with the speed panel (each point's speed and
// permitted speed along t) and the s-dot panel (s-dot, the joint velocities' bound and each
// point's bound along s), every polyline's numbers those of the reply's grid; a point's name
// is text, never markup; local and remote draw the same file.
TEST_F(TimeOptimalRpc, PlotDrawsTheReplysGridBounds) {
  const std::string path = dir_->file("plot_path.csv");
  std::ofstream(path) << "t,q1,q2,q3,q4,q5,q6\n"
                         "0,0,0.3,-0.5,0,0.4,0\n"
                         "0.6,0.3,0.4,-0.6,0.2,0.4,0.1\n"
                         "1.2,0.9,0.6,-0.9,0.5,0.2,0.4\n"
                         "2,1.5,0.8,-1.2,0.9,-0.1,0.8\n";
  const std::string flags =
      " --trajectory " + path +
      " --region chest --poi '<script>alert(1)</script>=0,0,0.15' --payload-mass 2"
      " --payload-com 0.05,0.01,0.015 --payload-inertia 0.02,0.03,0.04,0,0,0"
      " --payload-box 0,0,0.05,0.05,0.04,0.06 --time-optimal --grid 100 --period 0.01"
      " --acceleration-limits 3,4,4,4,4,4 --json --plot ";
  const std::string svg_path = dir_->file("timing.svg"), local_path = dir_->file("local.svg");
  const CliRun remote = run_cli("check-trajectory --server " + server_->address() +
                                " --robot puma560" + flags + svg_path);
  const CliRun local = run_cli("local check-trajectory --urdf " + kPumaUrdf + flags + local_path);
  ASSERT_EQ(remote.status, 0) << remote.err;
  ASSERT_EQ(local.status, 0) << local.err;
  EXPECT_EQ(remote.out, local.out);
  const std::string svg = read_file(svg_path);
  EXPECT_EQ(svg, read_file(local_path));
  EXPECT_EQ(std::system(("xmllint --noout " + svg_path).c_str()), 0);
  EXPECT_EQ(occurrences(svg, "<g data-panel=\"speed\">"), 1u);
  EXPECT_EQ(occurrences(svg, "<g data-panel=\"sdot\">"), 1u);
  EXPECT_EQ(svg.find("<script"), std::string::npos);
  EXPECT_NE(svg.find("data-point=\"&lt;script&gt;alert(1)&lt;/script&gt;\""), std::string::npos);

  const Json reply = parse_json(remote.out, "the reply");
  const Json& grid = reply["time_optimal"]["grid"];
  ASSERT_EQ(grid.size(), 101u);
  const Json& points = reply["points"];
  ASSERT_EQ(points.size(), 3u);  // tip, the point of interest, the leading point
  std::map<std::pair<std::string, std::string>, Series> expected;
  for (const Json& g : grid) {
    const double s = field(g, "s"), t = field(g, "t_s"), sdot = field(g, "sdot");
    expected[{"sdot", ""}].emplace_back(s, sdot);
    if (g.contains("joint_velocity_sdot_max")) {
      expected[{"joint-bound", ""}].emplace_back(s, field(g, "joint_velocity_sdot_max"));
    }
    ASSERT_EQ(g["points"].size(), points.size());
    for (std::size_t p = 0; p < points.size(); ++p) {
      std::string name = points[p]["name"].get<std::string>();
      if (name == "<script>alert(1)</script>") name = "&lt;script&gt;alert(1)&lt;/script&gt;";
      const Json& speed = g["points"][p];
      const double unit = field(speed, "speed_per_sdot_mps");
      expected[{"speed", name}].emplace_back(t, sdot * unit);
      if (!speed.contains("permitted_mps")) continue;
      const double permitted = field(speed, "permitted_mps");
      expected[{"permitted", name}].emplace_back(t, permitted);
      expected[{"point-bound", name}].emplace_back(s, permitted / unit);
    }
  }
  EXPECT_EQ(expected.size(), 2u + 3u * points.size());
  EXPECT_EQ(plotted(svg), expected);
}

// The server's log line of a CheckTrajectory call (written when its handler returns).
std::string logged_call(const ServerProcess& server, const std::string& request_id) {
  const std::regex line("[^\\n]*method=CheckTrajectory[^\\n]*request_id=" + request_id + "\\b");
  for (int attempt = 0; attempt < 3000; ++attempt) {  // up to 60 s
    const std::string log = server.log();
    std::smatch m;
    if (std::regex_search(log, m, line)) return m.str();
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  return "";
}

// The largest grid (200 000 intervals: 1.8 million re-check samples) with a 0.3 s deadline: the
// client sees DEADLINE_EXCEEDED, the handler returns with it (the solver reads the call's cancel
// flag at every grid point of every pass), and the server answers the next call.
TEST(TimeOptimalDeadline, LargeGridStopsAtItsDeadline) {
  TempDir dir;
  ServerProcess server(dir, dir.file("deadline.db"), {"--max-trajectory-grid", "200000"});
  auto stub = server.stub();
  const pb::CheckTrajectoryRequest request = time_optimal_message(200'000);
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::milliseconds(300));
  context.AddMetadata("x-request-id", "time-optimal-deadline");
  pb::CheckTrajectoryResponse reply;
  EXPECT_EQ(stub->CheckTrajectory(&context, request, &reply).error_code(),
            grpc::StatusCode::DEADLINE_EXCEEDED);
  const std::string line = logged_call(server, "time-optimal-deadline");
  ASSERT_THAT(line, HasSubstr("status=DEADLINE_EXCEEDED")) << server.log();
  std::cout << line << "\n";
  pb::CheckTrajectoryResponse small;
  const grpc::Status next = check(*stub, time_optimal_message(50), small);
  EXPECT_TRUE(next.ok()) << next.error_message();
}

double bytes_of(const std::string& figure, const std::string& unit) {
  const double value = std::stod(figure);
  for (const auto& [name, scale] : {std::pair{"bytes", 1.0}, std::pair{"KiB", 1024.0},
                                    std::pair{"MiB", 1048576.0}, std::pair{"GiB", 1073741824.0}}) {
    if (unit == name) return value * scale;
  }
  ADD_FAILURE() << "unit " << unit;
  return 0;
}

// A 20 000-interval request grows the server by no more than it reserves before solving (as a
// server with a small caller budget names it when it refuses the call) plus four times its reply
// (the samples' share, reserved once they are known: the message and its serialized copy). Under
// AddressSanitizer, whose bound below is loose anyway, 4 000 intervals (20 000 took 39 s there).
TEST(TimeOptimalMemory, TheReservationBoundsTheGrowth) {
  const int intervals = kAddressSanitizedBuild ? 4'000 : 20'000;
  const pb::CheckTrajectoryRequest request = time_optimal_message(intervals);
  TempDir dir;
  double reserved = 0;
  {
    ServerProcess small(
        dir, dir.file("small.db"),
        {"--max-memory", std::to_string(512 << 20), "--map-cache-bytes", std::to_string(256 << 20),
         "--max-caller-memory", std::to_string((kAddressSanitizedBuild ? 1 : 8) << 20)});
    auto stub = small.stub();
    pb::CheckTrajectoryResponse reply;
    const grpc::Status refused = check(*stub, request, reply);
    EXPECT_EQ(refused.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED)
        << refused.error_message();
    std::smatch m;
    const std::string message = refused.error_message();
    ASSERT_TRUE(std::regex_search(
        message, m,
        std::regex("CheckTrajectory \\(TIME_OPTIMAL, " + std::to_string(intervals) +
                   " grid intervals\\) needs up to ([0-9.]+) (bytes|KiB|MiB|GiB)")))
        << message;
    reserved = bytes_of(m[1], m[2]) + 2.0 * static_cast<double>(request.ByteSizeLong());
  }
  ServerProcess server(dir, dir.file("large.db"));
  auto stub = server.stub();
  {  // the robot's model is loaded by a small call first: it is cached, outside the call's share
    pb::CheckTrajectoryResponse small_reply;
    ASSERT_TRUE(check(*stub, time_optimal_message(50), small_reply).ok());
  }
  const std::size_t before = proc_bytes(server.pid(), "VmRSS");
  pb::CheckTrajectoryResponse reply;
  const grpc::Status status = check(*stub, request, reply);
  ASSERT_TRUE(status.ok()) << status.error_message();
  const std::size_t peak = proc_bytes(server.pid(), "VmHWM");
  const double growth = static_cast<double>(peak) - static_cast<double>(before);
  const double bound = reserved + 4.0 * static_cast<double>(reply.ByteSizeLong());
  std::cout << "TIME_OPTIMAL at " << intervals << " grid intervals: reserved " << reserved / 1048576
            << " MiB before solving, reply " << reply.ByteSizeLong() / 1048576.0 << " MiB, grew "
            << growth / 1048576 << " MiB\n";
  // AddressSanitizer adds its redzones to every block and keeps freed ones in quarantine.
  EXPECT_LE(growth, kAddressSanitizedBuild ? 3 * bound + 512.0 * 1048576 : bound);
}

}  // namespace
}  // namespace safetymap::testing
