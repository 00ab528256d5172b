// CheckTrajectory in TIME_OPTIMAL mode against the real safetymapd and the CLI's
// check-trajectory --time-optimal, local and remote: the reply equals the engine's run
// in-process, bit for bit; the server's limits (--max-trajectory-grid,
// --max-trajectory-output-samples) and every missing or bad acceleration limit are named; local
// and remote print the same bytes, and --out writes the sampled trajectory.
#include <gmock/gmock.h>
#include <google/protobuf/util/message_differencer.h>

#include <fstream>
#include <iostream>
#include <regex>
#include <sstream>
#include <thread>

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
    server_ = new ServerProcess(
        *dir_, dir_->file("time_optimal.db"),
        {"--max-trajectory-grid", "500", "--max-trajectory-output-samples", "5000"});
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
  Workspace ws(puma);
  rpc::to_proto(engine::time_optimal_trajectory(puma, ws, timing), puma.joint_names(), &expected);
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
                "acceleration_limits or acceleration_limit_all_radps2)");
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
// (the samples' share, reserved once they are known: the message and its serialized copy).
TEST(TimeOptimalMemory, TheReservationBoundsTheGrowth) {
  const pb::CheckTrajectoryRequest request = time_optimal_message(20'000);
  TempDir dir;
  double reserved = 0;
  {
    ServerProcess small(
        dir, dir.file("small.db"),
        {"--max-memory", std::to_string(512 << 20), "--map-cache-bytes", std::to_string(256 << 20),
         "--max-caller-memory", std::to_string(8 << 20)});
    auto stub = small.stub();
    pb::CheckTrajectoryResponse reply;
    const grpc::Status refused = check(*stub, request, reply);
    EXPECT_EQ(refused.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED)
        << refused.error_message();
    std::smatch m;
    const std::string message = refused.error_message();
    ASSERT_TRUE(std::regex_search(
        message, m,
        std::regex("CheckTrajectory \\(TIME_OPTIMAL, 20000 grid intervals\\) needs up to "
                   "([0-9.]+) (bytes|KiB|MiB|GiB)")))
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
  std::cout << "TIME_OPTIMAL at 20000 grid intervals: reserved " << reserved / 1048576
            << " MiB before solving, reply " << reply.ByteSizeLong() / 1048576.0 << " MiB, grew "
            << growth / 1048576 << " MiB\n";
  // AddressSanitizer adds its redzones to every block and keeps freed ones in quarantine.
  EXPECT_LE(growth, kAddressSanitizedBuild ? 3 * bound + 512.0 * 1048576 : bound);
}

}  // namespace
}  // namespace safetymap::testing
