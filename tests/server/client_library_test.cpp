// safetymap::Client (client/library, installed as SafetyMap::client) against the real server:
// every method returns the server's reply unchanged (the same bytes as a plain stub call),
// failures are ClientErrors with the status code and the server's message, build progress
// reaches the callback, bad options are refused by name, TLS and tokens.
#include <fstream>
#include <numbers>
#include <sstream>
#include <utility>

#include <gmock/gmock.h>

#include "client/library/client.hpp"
#include "server_harness.hpp"
#include "test_certificates.hpp"

namespace safetymap::testing {
namespace {

using ::testing::HasSubstr;
using ::testing::StartsWith;

ClientOptions with_deadline() {
  ClientOptions options;
  options.deadline_s = 60;
  return options;
}

/// The ClientError `call` throws (fails the test when it throws none).
template <typename Call>
ClientError error_of(Call&& call) {
  try {
    call();
  } catch (const ClientError& error) {
    return error;
  }
  ADD_FAILURE() << "no ClientError";
  return ClientError(grpc::StatusCode::OK, "");
}

pb::QueryPointRequest puma_query() {
  pb::QueryPointRequest request;
  request.set_robot("puma560");
  pb::Configuration* configuration = request.add_configurations();
  for (double q : {0.3, 0.8, -1.2, 0.4, 0.9, 0.2}) configuration->add_joint_positions_rad(q);
  request.mutable_direction()->set_x(1.0);
  request.mutable_payload()->set_mass_kg(2.0);
  request.mutable_payload()->mutable_com_m()->set_x(0.05);
  request.mutable_payload()->mutable_inertia_kgm2()->set_ixx(0.2);
  request.mutable_payload()->mutable_inertia_kgm2()->set_iyy(0.3);
  request.mutable_payload()->mutable_inertia_kgm2()->set_izz(0.4);
  request.add_regions("hand_fingers");
  return request;
}

pb::CheckTrajectoryRequest ur5e_trajectory(int waypoints) {
  pb::CheckTrajectoryRequest request;
  request.set_robot("ur5e");
  for (int k = 0; k < waypoints; ++k) {
    pb::TrajectoryWaypoint* w = request.add_waypoints();
    w->set_t_s(0.1 * k);
    for (int j = 0; j < 6; ++j) w->add_joint_positions_rad(0.3 * k - 0.5 + 0.1 * j);
  }
  request.add_regions("hand_fingers");
  request.set_resolution(3);
  return request;
}

TEST(ClientLibrary, EveryMethodReturnsTheServersReply) {
  TempDir dir;
  ServerProcess server(dir, dir.file("client.db"));
  Client client(server.address(), with_deadline());
  const auto stub = server.stub();
  EXPECT_EQ(client.health(), health::HealthCheckResponse::SERVING);
  EXPECT_EQ(client.health("safetymap.v1.SafetyMap"), health::HealthCheckResponse::SERVING);

  pb::ListRobotsResponse robots;
  ASSERT_TRUE(stub->ListRobots(context().get(), pb::ListRobotsRequest(), &robots).ok());
  const std::vector<pb::Robot> listed = client.robots();
  ASSERT_EQ(listed.size(), 3u);
  for (int i = 0; i < robots.robots_size(); ++i)
    EXPECT_EQ(listed[i].SerializeAsString(), robots.robots(i).SerializeAsString());
  EXPECT_EQ(client.robot("puma560").dof(), 6);

  const pb::QueryPointRequest query = puma_query();
  pb::QueryPointResponse want_query;
  ASSERT_TRUE(stub->QueryPoint(context().get(), query, &want_query).ok());
  const pb::QueryPointResponse got_query = client.query(query);
  ASSERT_EQ(got_query.results_size(), 1);
  EXPECT_GT(got_query.results(0).tip().reflected_mass().mass_kg(), 0.0);
  EXPECT_EQ(got_query.SerializeAsString(), want_query.SerializeAsString());

  const pb::CheckTrajectoryRequest trajectory = ur5e_trajectory(4);
  pb::CheckTrajectoryResponse want_check;
  ASSERT_TRUE(stub->CheckTrajectory(context().get(), trajectory, &want_check).ok());
  const pb::CheckTrajectoryResponse got_check = client.check_trajectory(trajectory);
  EXPECT_EQ(got_check.checked_samples(), 3 * (3 + 2));
  EXPECT_EQ(got_check.SerializeAsString(), want_check.SerializeAsString());

  pb::BuildMapRequest build;
  build.set_robot("puma560");
  *build.mutable_params() = small_map(500, 2);
  std::vector<double> fractions;
  const pb::BuildResult built = client.build_map(
      build, [&](const pb::BuildProgress& p) { fractions.push_back(p.fraction()); });
  EXPECT_EQ(built.map().sample_count(), 500);
  EXPECT_FALSE(built.from_cache());
  ASSERT_FALSE(fractions.empty());
  EXPECT_TRUE(std::is_sorted(fractions.begin(), fractions.end()));
  EXPECT_TRUE(client.build_map(build).from_cache());  // no callback: fine

  pb::UpdatePayloadRequest update;
  update.mutable_map()->set_map_id(built.map().map_id());
  *update.mutable_payload() = query.payload();
  update.add_cuboids(0);
  update.add_regions("hand_fingers");
  pb::UpdatePayloadResponse want_update;
  ASSERT_TRUE(stub->UpdatePayload(context().get(), update, &want_update).ok());
  const pb::UpdatePayloadResponse got_update = client.update_payload(update);
  EXPECT_EQ(got_update.cells_size(), 6);
  EXPECT_EQ(got_update.mass_matrix_evaluations(), 0u);
  EXPECT_EQ(got_update.SerializeAsString(), want_update.SerializeAsString());
}

// The whole arm's robot data (issue #26): registered with a capsule and a link's regions, read
// back from GetRobot with the URDF's collision cylinders, the same bytes as a plain stub call;
// a bad capsule is a ClientError naming the link.
TEST(ClientLibrary, RegistersAndReadsBackLinkCapsulesRegionsAndShapes) {
  TempDir dir;
  ServerProcess server(dir, dir.file("client.db"));
  Client client(server.address(), with_deadline());
  std::ifstream file(std::string(SAFETYMAP_SOURCE_DIR) +
                     "/tests/fixtures/iiwa14_primitive_collision.urdf");
  std::stringstream urdf;
  urdf << file.rdbuf();
  pb::RegisterRobotRequest request;
  request.set_name("iiwa_client");
  request.set_urdf(urdf.str());
  pb::LinkCapsule* capsule = request.add_link_capsules();
  capsule->set_link("iiwa_link_6");
  capsule->set_radius_m(0.06);
  for (const double v : {0.0, 0.0, 0.0, 0.0, 0.081, 0.0}) capsule->add_segment_m(v);
  pb::LinkRegions* regions = request.add_link_regions();
  regions->set_link("iiwa_link_2");
  regions->add_regions("chest");
  const pb::Robot registered = client.register_robot(request);
  const pb::Robot read_back = client.robot("iiwa_client");
  EXPECT_EQ(read_back.SerializeAsString(), registered.SerializeAsString());
  pb::GetRobotRequest get;
  get.set_robot("iiwa_client");
  pb::GetRobotResponse stub_reply;
  ASSERT_TRUE(server.stub()->GetRobot(context().get(), get, &stub_reply).ok());
  EXPECT_EQ(read_back.SerializeAsString(), stub_reply.robot().SerializeAsString());
  ASSERT_EQ(read_back.link_shapes_size(), 6);  // 5 cylinders of the URDF, then the capsule
  for (int k = 0; k < 5; ++k) {
    EXPECT_EQ(read_back.link_shapes(k).link(), "iiwa_link_" + std::to_string(k + 1));
    EXPECT_EQ(read_back.link_shapes(k).kind(), "cylinder");
    EXPECT_EQ(read_back.link_shapes(k).source(), "urdf_collision");
  }
  EXPECT_EQ(read_back.link_shapes(5).kind(), "capsule");
  EXPECT_EQ(read_back.link_shapes(5).source(), "link_capsule");
  EXPECT_EQ(read_back.link_shapes(5).radius_m(), 0.06);
  ASSERT_EQ(read_back.link_capsules_size(), 1);
  EXPECT_EQ(read_back.link_capsules(0).SerializeAsString(), capsule->SerializeAsString());
  ASSERT_EQ(read_back.link_regions_size(), 1);
  EXPECT_EQ(read_back.link_regions(0).SerializeAsString(), regions->SerializeAsString());

  request.set_name("iiwa_bad_capsule");
  request.mutable_link_capsules(0)->set_radius_m(-0.1);
  const ClientError bad = error_of([&] { client.register_robot(request); });
  EXPECT_EQ(bad.code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(bad.message(), HasSubstr("iiwa_link_6"));
  EXPECT_THAT(bad.message(), HasSubstr("-0.1"));
}

TEST(ClientLibrary, FailuresAreClientErrorsWithCodeAndMessage) {
  TempDir dir;
  ServerProcess server(dir, dir.file("client.db"));
  Client client(server.address(), with_deadline());

  pb::QueryPointRequest query = puma_query();
  query.set_robot("no_such_robot");
  const ClientError missing = error_of([&] { client.query(query); });
  EXPECT_EQ(missing.code(), grpc::StatusCode::NOT_FOUND);
  EXPECT_STREQ(missing.code_name(), "NOT_FOUND");
  EXPECT_THAT(missing.message(), HasSubstr("robot 'no_such_robot' does not exist"));
  EXPECT_EQ(std::string(missing.what()), "NOT_FOUND: " + missing.message());

  const ClientError short_trajectory =
      error_of([&] { client.check_trajectory(ur5e_trajectory(1)); });
  EXPECT_EQ(short_trajectory.code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(short_trajectory.message(),
              HasSubstr("waypoints has 1 waypoint; a trajectory needs at least 2"));

  pb::BuildMapRequest build;
  build.set_robot("no_such_robot");
  const ClientError no_robot = error_of([&] { client.build_map(build); });
  EXPECT_EQ(no_robot.code(), grpc::StatusCode::NOT_FOUND);

  EXPECT_EQ(error_of([&] { client.health("no.such.Service"); }).code(),
            grpc::StatusCode::NOT_FOUND);
}

TEST(ClientLibrary, AThrowingProgressCallbackEndsTheBuildCall) {
  TempDir dir;
  ServerProcess server(dir, dir.file("client.db"));
  Client client(server.address(), with_deadline());
  struct Stop {};
  pb::BuildMapRequest build;
  build.set_robot("puma560");
  *build.mutable_params() = small_map(5000, 9);
  EXPECT_THROW(client.build_map(build, [](const pb::BuildProgress&) { throw Stop{}; }), Stop);
  EXPECT_EQ(client.health(), health::HealthCheckResponse::SERVING);  // the client goes on
}

TEST(ClientLibrary, BadOptionsAreRefusedByName) {
  ClientOptions token;
  token.token = "two words";
  EXPECT_THAT(error_of([&] { Client("127.0.0.1:1", token); }).message(),
              StartsWith("token: not a bearer token"));
  ClientOptions deadline;
  deadline.deadline_s = 0;
  EXPECT_THAT(error_of([&] { Client("127.0.0.1:1", deadline); }).message(),
              StartsWith("deadline_s: 0"));
  ClientOptions half_mutual;
  half_mutual.channel.tls_cert_chain_pem = "-----BEGIN CERTIFICATE-----";
  const ClientError error = error_of([&] { Client("127.0.0.1:1", half_mutual); });
  EXPECT_EQ(error.code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(error.message(), HasSubstr("tls_cert_chain_pem and tls_private_key_pem"));
  EXPECT_TRUE(is_bearer_token("abc-._~+/=="));
  EXPECT_FALSE(is_bearer_token("=abc"));
  EXPECT_FALSE(is_bearer_token("a=b"));
}

// The PUMA 560 with the paper's 2 kg payload and a tool point, against chest and hands.
pb::SpeedLimitSetup puma_stream_setup() {
  pb::SpeedLimitSetup setup;
  setup.set_robot("puma560");
  *setup.mutable_payload() = puma_query().payload();
  pb::TrajectoryPoint* tool = setup.add_points();
  tool->mutable_point()->set_name("tool");
  tool->mutable_point()->mutable_position_m()->set_z(0.1);
  setup.add_regions("chest");
  setup.add_regions("hand_fingers");
  return setup;
}

// Smooth PUMA 560 states within its joint limits (joints 2 and 3 in their middle), some faster
// than its velocity limits, the fourth standing still.
struct PumaState {
  std::vector<double> q, qd;
};

PumaState puma_state(int k) {
  std::vector<double> q(6), qd(6);
  for (int i = 0; i < 6; ++i) {
    const double angle = 0.37 * k + 2 * std::numbers::pi * i / 6;
    q[i] = (i == 1 ? 1.57 : i == 2 ? -1.57 : 0.0) + 0.4 * std::sin(angle);
    qd[i] = k == 3 ? 0.0 : 2.0 * std::cos(angle);
  }
  return {q, qd};
}

TEST(ClientLibrary, SpeedLimitStreamRepliesAreTheRawStubs) {
  TempDir dir;
  ServerProcess server(dir, dir.file("client.db"));
  Client client(server.address(), with_deadline());
  const auto stub = server.stub();
  auto raw_context = context(60);
  auto raw = stub->StreamSpeedLimit(raw_context.get());
  const std::unique_ptr<SpeedLimitStream> stream = client.stream_speed_limit(puma_stream_setup());
  pb::SpeedLimitSetup hands = puma_stream_setup();
  hands.clear_regions();
  hands.add_regions("hand_fingers");
  int limited = 0;
  for (int k = 0; k < 30; ++k) {
    SCOPED_TRACE("state " + std::to_string(k));
    const PumaState state = puma_state(k);
    const std::vector<double>& q = state.q;
    const std::vector<double>& qd = state.qd;
    pb::SpeedLimitRequest message;
    message.set_sequence(k + 1);
    message.mutable_joint_positions_rad()->Add(q.begin(), q.end());
    message.mutable_joint_velocities_radps()->Add(qd.begin(), qd.end());
    if (k == 0) *message.mutable_setup() = puma_stream_setup();
    if (k == 20) {  // a new setup mid-stream, on both
      *message.mutable_setup() = hands;
      stream->change_setup(hands);
    }
    ASSERT_TRUE(raw->Write(message));
    pb::SpeedLimitResponse want;
    ASSERT_TRUE(raw->Read(&want));
    const pb::SpeedLimitResponse& got = stream->next(q, qd);
    EXPECT_EQ(got.sequence(), static_cast<std::uint64_t>(k + 1));
    EXPECT_EQ(got.SerializeAsString(), want.SerializeAsString());
    if (k == 0 || k == 20) {
      EXPECT_GE(got.points_size(), 2);  // the points of each setup
    }
    limited += got.scaling() < 1;
  }
  EXPECT_GT(limited, 0);  // the states do reach the limit
  EXPECT_EQ(stream->sent(), 30u);
  stream->close();
  stream->close();  // once is enough; again is nothing
  const PumaState state = puma_state(0);
  const std::vector<double>& q = state.q;
  const std::vector<double>& qd = state.qd;
  const ClientError closed = error_of([&] { stream->next(q, qd); });
  EXPECT_EQ(closed.code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_THAT(closed.message(), HasSubstr("the speed-limit stream is closed"));
  raw->WritesDone();
  EXPECT_TRUE(raw->Finish().ok());
}

TEST(ClientLibrary, SpeedLimitStreamFailuresCarryTheServersStatus) {
  TempDir dir;
  ServerProcess server(dir, dir.file("client.db"));
  Client client(server.address(), with_deadline());
  {  // a bad state: the server's message names the message and the field
    const auto stream = client.stream_speed_limit(puma_stream_setup());
    PumaState state = puma_state(1);
    std::vector<double>& q = state.q;
    std::vector<double>& qd = state.qd;
    EXPECT_LE(stream->next(q, qd).scaling(), 1.0);
    q.pop_back();
    const ClientError bad = error_of([&] { stream->next(q, qd); });
    EXPECT_EQ(bad.code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_THAT(bad.message(), HasSubstr("message 1: joint_positions_rad"));
    q.push_back(0.0);
    EXPECT_EQ(error_of([&] { stream->next(q, qd); }).code(), grpc::StatusCode::FAILED_PRECONDITION);
  }
  {  // an unknown robot, at the first state
    pb::SpeedLimitSetup setup = puma_stream_setup();
    setup.set_robot("no_such_robot");
    const auto stream = client.stream_speed_limit(setup);
    const PumaState state = puma_state(1);
    const std::vector<double>& q = state.q;
    const std::vector<double>& qd = state.qd;
    const ClientError missing = error_of([&] { stream->next(q, qd); });
    EXPECT_EQ(missing.code(), grpc::StatusCode::NOT_FOUND);
    EXPECT_THAT(missing.message(), HasSubstr("robot 'no_such_robot' does not exist"));
  }
  pb::SpeedLimitSetup unnamed = puma_stream_setup();
  unnamed.clear_robot();
  EXPECT_THAT(error_of([&] { client.stream_speed_limit(unnamed); }).message(),
              StartsWith("setup.robot: empty"));
  {  // a stream dropped while open is cancelled; the server goes on
    const auto stream = client.stream_speed_limit(puma_stream_setup());
    const PumaState state = puma_state(2);
    const std::vector<double>& q = state.q;
    const std::vector<double>& qd = state.qd;
    stream->next(q, qd);
  }
  EXPECT_EQ(client.health(), health::HealthCheckResponse::SERVING);
}

TEST(ClientLibrary, TlsAndTokens) {
  TempDir dir;
  if (!make_certificates(dir)) GTEST_SKIP() << "openssl is not available";
  const std::string d = dir.path();
  const std::string reader = "reader-" + std::string(32, 'r');
  const std::string tokens = dir.file("tokens");
  { std::ofstream(tokens) << "reader " << reader << "\n"; }
  std::filesystem::permissions(
      tokens, std::filesystem::perms::owner_read | std::filesystem::perms::owner_write);
  ServerProcess server(
      dir, dir.file("tls.db"),
      {"--tls-cert", d + "/server.pem", "--tls-key", d + "/server.key", "--tokens-file", tokens},
      WaitFor::kPort);

  ClientOptions options = with_deadline();
  options.channel.tls_root_certs_pem = read_text(d + "/ca.pem");
  options.token = reader;
  Client client(server.address(), options);
  const auto until = Clock::now() + std::chrono::seconds(30);
  while (Clock::now() < until) {  // the port is open; wait until the server is SERVING
    try {
      if (client.health() == health::HealthCheckResponse::SERVING) break;
    } catch (const ClientError&) {
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  EXPECT_EQ(client.robots().size(), 3u);

  options.token.clear();
  const ClientError anonymous = error_of([&] { Client(server.address(), options).robots(); });
  EXPECT_EQ(anonymous.code(), grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_THAT(anonymous.message(), HasSubstr("missing credentials"));

  ClientOptions plain = with_deadline();
  plain.token = reader;
  EXPECT_EQ(error_of([&] { Client(server.address(), plain).robots(); }).code(),
            grpc::StatusCode::UNAVAILABLE);
}

}  // namespace
}  // namespace safetymap::testing
