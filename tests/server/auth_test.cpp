// Token authentication against the real server: every SafetyMap method needs a known bearer
// token (UNAUTHENTICATED otherwise), admin methods need the admin role (PERMISSION_DENIED for a
// reader), health stays open, tokens come from a private file or the environment and never
// reach a log or a message, the CLI and the Python client send them, over plaintext, TLS and
// mutual TLS. Without tokens authentication is off and the server says so.
#include <sys/stat.h>

#include <cstdlib>
#include <random>
#include <sstream>
#include <thread>

#include <gmock/gmock.h>
#include <grpcpp/security/credentials.h>

#include "rpc/methods.hpp"
#include "rpc_call.hpp"
#include "server_harness.hpp"
#include "test_certificates.hpp"

namespace safetymap::testing {
namespace {

using ::testing::HasSubstr;
using ::testing::Not;

// A fresh random token (hex), different in every run.
std::string random_token(const std::string& prefix) {
  static std::mt19937_64 random(std::random_device{}());
  char hex[33];
  std::snprintf(hex, sizeof(hex), "%016llx%016llx", static_cast<unsigned long long>(random()),
                static_cast<unsigned long long>(random()));
  return prefix + hex;
}

std::string write_file(const TempDir& dir, const std::string& name, const std::string& text,
                       mode_t mode) {
  const std::string path = dir.file(name);
  std::ofstream(path) << text;
  ::chmod(path.c_str(), mode);
  return path;
}

// One valid request per method; the planar robot and its map exist in the fixture's database.
std::vector<std::pair<std::string, std::unique_ptr<google::protobuf::Message>>> reader_requests() {
  std::vector<std::pair<std::string, std::unique_ptr<google::protobuf::Message>>> out;
  out.emplace_back("ListRobots", std::make_unique<pb::ListRobotsRequest>());
  auto get = std::make_unique<pb::GetRobotRequest>();
  get->set_robot("puma560");
  out.emplace_back("GetRobot", std::move(get));
  out.emplace_back("ListMaps", std::make_unique<pb::ListMapsRequest>());
  out.emplace_back("ListBodyRegions", std::make_unique<pb::ListBodyRegionsRequest>());
  auto samples = std::make_unique<pb::ExportSamplesRequest>();
  samples->mutable_map()->set_map_id(1);
  out.emplace_back("ExportSamples", std::move(samples));
  auto map = std::make_unique<pb::GetMapRequest>();
  map->mutable_map()->set_map_id(1);
  map->add_cuboids(0);
  out.emplace_back("GetMap", std::move(map));
  auto payload = std::make_unique<pb::UpdatePayloadRequest>();
  payload->mutable_map()->set_map_id(1);
  payload->mutable_payload()->set_mass_kg(1);
  payload->add_cuboids(0);
  out.emplace_back("UpdatePayload", std::move(payload));
  auto query = std::make_unique<pb::QueryPointRequest>();
  query->set_robot("planar");
  query->add_configurations()->add_joint_positions_rad(0.3);
  query->mutable_configurations(0)->add_joint_positions_rad(0.6);
  query->mutable_direction()->set_x(1);
  out.emplace_back("QueryPoint", std::move(query));
  auto trajectory = std::make_unique<pb::CheckTrajectoryRequest>();
  trajectory->set_robot("puma560");
  trajectory->add_regions("chest");
  for (double t : {0.0, 1.0}) {
    pb::TrajectoryWaypoint* w = trajectory->add_waypoints();
    w->set_t_s(t);
    for (int j = 0; j < 6; ++j) w->add_joint_positions_rad(0.1 * t * j);
  }
  out.emplace_back("CheckTrajectory", std::move(trajectory));
  auto limit = std::make_unique<pb::SpeedLimitRequest>();
  limit->mutable_setup()->set_robot("puma560");
  limit->mutable_setup()->add_regions("chest");
  for (int j = 0; j < 6; ++j) {
    limit->add_joint_positions_rad(0.1 * j);
    limit->add_joint_velocities_radps(0.2);
  }
  out.emplace_back("StreamSpeedLimit", std::move(limit));
  return out;
}

// The admin methods, each acting on its own robot `name` (registered by the first).
std::vector<std::pair<std::string, std::unique_ptr<google::protobuf::Message>>> admin_requests(
    const std::string& name) {
  std::vector<std::pair<std::string, std::unique_ptr<google::protobuf::Message>>> out;
  auto reg = std::make_unique<pb::RegisterRobotRequest>();
  reg->set_name(name);
  // Different content per name (a comment), so that each registration is a new robot.
  reg->set_urdf(kPlanarUrdf + "<!-- " + name + " -->");
  out.emplace_back("RegisterRobot", std::move(reg));
  auto build = std::make_unique<pb::BuildMapRequest>();
  build->set_robot(name);
  *build->mutable_params() = small_map(500);
  out.emplace_back("BuildMap", std::move(build));
  auto del = std::make_unique<pb::DeleteRobotRequest>();
  del->set_robot(name);
  out.emplace_back("DeleteRobot", std::move(del));
  return out;
}

void expect_code(const grpc::Status& status, grpc::StatusCode code, const std::string& part) {
  EXPECT_EQ(status.error_code(), code) << status.error_message();
  EXPECT_THAT(status.error_message(), HasSubstr(part));
}

class Auth : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new TempDir;
    admin_ = new std::string(random_token("adm-"));
    reader_ = new std::string(random_token("rdr-"));
    const std::string file =
        write_file(*dir_, "tokens",
                   "# role token\nadmin " + *admin_ + "\n\n  reader\t" + *reader_ + "  \n", 0600);
    server_ = new ServerProcess(*dir_, dir_->file("auth.db"),
                                {"--tokens-file", file, "--log-level", "debug"});
    // The fixture's robot and map (map 1) for the reader calls.
    auto stub = server_->stub();
    pb::RegisterRobotRequest reg;
    reg.set_name("planar");
    reg.set_urdf(kPlanarUrdf);
    ASSERT_TRUE(call(*stub, reg, *admin_).ok());
    pb::BuildMapRequest build;
    build.set_robot("planar");
    *build.mutable_params() = small_map(500);
    ASSERT_TRUE(call(*stub, build, *admin_).ok());
  }
  static void TearDownTestSuite() {
    delete server_;
    delete admin_;
    delete reader_;
    delete dir_;
  }
  void SetUp() override { stub_ = server_->stub(); }

  static TempDir* dir_;
  static ServerProcess* server_;
  static std::string* admin_;
  static std::string* reader_;
  std::unique_ptr<pb::SafetyMap::Stub> stub_;
};

TempDir* Auth::dir_ = nullptr;
ServerProcess* Auth::server_ = nullptr;
std::string* Auth::admin_ = nullptr;
std::string* Auth::reader_ = nullptr;

TEST_F(Auth, TheStartupLogCountsTheTokensAndWarnsWithoutTls) {
  EXPECT_THAT(server_->log(), HasSubstr("auth mode=token admin_tokens=1 reader_tokens=1"));
  EXPECT_THAT(server_->log(), HasSubstr("auth_without_tls"));
}

TEST_F(Auth, EveryMethodRefusesAMissingMalformedOrUnknownToken) {
  auto requests = reader_requests();
  for (auto& request : admin_requests("never_registered")) requests.push_back(std::move(request));
  // Every method of the service's descriptor, each with a request of its own input type.
  const google::protobuf::ServiceDescriptor& service = rpc::service_descriptor();
  ASSERT_EQ(requests.size(), static_cast<std::size_t>(service.method_count()));
  for (const auto& [method, request] : requests) {
    const google::protobuf::MethodDescriptor* described = service.FindMethodByName(method);
    ASSERT_NE(described, nullptr) << method;
    EXPECT_EQ(described->input_type(), request->GetDescriptor()) << method;
  }
  for (const auto& [method, request] : requests) {
    SCOPED_TRACE(method);
    expect_code(call(*stub_, *request), grpc::StatusCode::UNAUTHENTICATED,
                "missing credentials: send the metadata 'authorization: Bearer <token>'");
    expect_code(call(*stub_, *request, random_token("unknown-")), grpc::StatusCode::UNAUTHENTICATED,
                "the bearer token is not known to this server");
    // The token of a reader with one character changed is unknown too.
    std::string near = *reader_;
    near.back() = near.back() == '0' ? '1' : '0';
    expect_code(call(*stub_, *request, near), grpc::StatusCode::UNAUTHENTICATED, "not known");
    auto c = context();
    c->AddMetadata("authorization", "Basic " + *admin_);
    pb::ListRobotsResponse robots;
    expect_code(stub_->ListRobots(c.get(), {}, &robots), grpc::StatusCode::UNAUTHENTICATED,
                "authorization: expected 'Bearer <token>'");
  }
  auto twice = context();
  twice->AddMetadata("authorization", "Bearer " + *admin_);
  twice->AddMetadata("authorization", "Bearer " + *reader_);
  pb::ListRobotsResponse robots;
  expect_code(stub_->ListRobots(twice.get(), {}, &robots), grpc::StatusCode::UNAUTHENTICATED,
              "more than once");
  // Nothing was registered.
  auto listing = context();
  listing->AddMetadata("authorization", "Bearer " + *reader_);
  ASSERT_TRUE(stub_->ListRobots(listing.get(), {}, &robots).ok());
  for (const pb::Robot& r : robots.robots()) EXPECT_NE(r.name(), "never_registered");
}

TEST_F(Auth, AReaderMayQueryButNotRegisterBuildOrDelete) {
  for (const auto& [method, request] : reader_requests()) {
    const grpc::Status status = call(*stub_, *request, *reader_);
    EXPECT_TRUE(status.ok()) << method << ": " << status.error_message();
  }
  // Admin methods on an existing robot: refused before anything is done.
  for (const auto& [method, request] : admin_requests("planar")) {
    expect_code(call(*stub_, *request, *reader_), grpc::StatusCode::PERMISSION_DENIED,
                method + " needs the admin role; the token has the reader role");
  }
  pb::GetRobotRequest get;
  get.set_robot("planar");
  pb::GetRobotResponse robot;
  auto c = context();
  c->AddMetadata("authorization", "Bearer " + *reader_);
  ASSERT_TRUE(stub_->GetRobot(c.get(), get, &robot).ok());
  EXPECT_EQ(robot.maps_size(), 1);  // the map of 500 samples only; nothing new was built
}

TEST_F(Auth, AnAdminMayDoEverything) {
  for (const auto& [method, request] : admin_requests("admin_arm")) {
    const grpc::Status status = call(*stub_, *request, *admin_);
    EXPECT_TRUE(status.ok()) << method << ": " << status.error_message();
  }
  for (const auto& [method, request] : reader_requests()) {
    const grpc::Status status = call(*stub_, *request, *admin_);
    EXPECT_TRUE(status.ok()) << method << ": " << status.error_message();
  }
  // The scheme is case-insensitive (RFC 7235).
  auto c = context();
  c->AddMetadata("authorization", "bEaReR " + *admin_);
  pb::ListRobotsResponse robots;
  EXPECT_TRUE(stub_->ListRobots(c.get(), {}, &robots).ok());
}

TEST_F(Auth, HealthStaysOpenForProbes) {
  EXPECT_EQ(server_->health_status(), health::HealthCheckResponse::SERVING);
  EXPECT_EQ(server_->health_status("safetymap.v1.SafetyMap"), health::HealthCheckResponse::SERVING);
  const CliRun r = run_cli("health --server " + server_->address());
  EXPECT_EQ(r.status, 0) << r.err;
}

TEST_F(Auth, TheCliSendsTheTokenFromItsFlagOrTheEnvironmentAndNeverPrintsIt) {
  const std::string to = " --server " + server_->address();
  CliRun r = run_cli("robots --csv" + to);
  EXPECT_EQ(r.status, 1);
  EXPECT_THAT(r.err, HasSubstr("UNAUTHENTICATED: missing credentials"));
  r = run_cli("robots --csv" + to + " --token " + *reader_);
  EXPECT_EQ(r.status, 0) << r.err;
  EXPECT_THAT(r.out, HasSubstr("planar"));
  r = run_cli("delete --robot planar" + to + " --token " + *reader_);
  EXPECT_EQ(r.status, 1);
  EXPECT_THAT(r.err, HasSubstr("PERMISSION_DENIED: DeleteRobot needs the admin role"));
  EXPECT_THAT(r.out + r.err, Not(HasSubstr(*reader_)));
  const std::string wrong = random_token("wrong-");
  r = run_cli("robots" + to + " --token " + wrong);
  EXPECT_EQ(r.status, 1);
  EXPECT_THAT(r.out + r.err, Not(HasSubstr(wrong)));
  r = run_cli("robots" + to + " --token 'has space'");
  EXPECT_EQ(r.status, 2);
  EXPECT_THAT(r.err, HasSubstr("--token: not a bearer token"));
  EXPECT_THAT(r.err, Not(HasSubstr("has space")));

  const std::string urdf = dir_->file("env_arm.urdf");
  std::ofstream(urdf) << kPlanarUrdf << "<!-- env_arm -->";
  ::setenv("SAFETYMAP_TOKEN", admin_->c_str(), 1);
  r = run_cli("register --urdf " + urdf + " --name ur5e_env" + to);
  const CliRun deleted = run_cli("delete --robot ur5e_env" + to);
  ::unsetenv("SAFETYMAP_TOKEN");
  EXPECT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(deleted.status, 0) << deleted.err;
  EXPECT_THAT(r.out + r.err + deleted.out + deleted.err, Not(HasSubstr(*admin_)));
}

TEST_F(Auth, TokensNeverReachTheLog) {
  const std::string unknown = random_token("unknown-");
  for (const std::string& token : {*admin_, *reader_, unknown}) {
    for (const auto& [method, request] : reader_requests()) call(*stub_, *request, token);
    pb::DeleteRobotRequest del;
    del.set_robot("nobody");
    call(*stub_, del, token);
  }
  const std::string log = server_->log();
  EXPECT_THAT(log, HasSubstr("status=UNAUTHENTICATED"));
  EXPECT_THAT(log, HasSubstr("status=NOT_FOUND"));
  for (const std::string& token : {*admin_, *reader_, unknown})
    EXPECT_THAT(log, Not(HasSubstr(token)));
}

// The token id docs/security.md gives: `printf %s TOKEN | sha256sum | cut -c1-12`.
std::string documented_token_id(const std::string& token) {
  const std::string command = "printf %s '" + token + "' | sha256sum | cut -c1-12";
  FILE* pipe = ::popen(command.c_str(), "r");
  char digits[13] = {};
  const std::size_t n = pipe ? std::fread(digits, 1, 12, pipe) : 0;
  if (pipe) ::pclose(pipe);
  return "sha256:" + std::string(digits, n);
}

// The log line of the call `method` that ended with `status` (the last one).
std::string call_line(const std::string& log, const std::string& method,
                      const std::string& status) {
  std::istringstream lines(log);
  std::string line, found;
  while (std::getline(lines, line)) {
    if (line.find("method=" + method) != std::string::npos &&
        line.find("status=" + status) != std::string::npos) {
      found = line;
    }
  }
  return found;
}

TEST_F(Auth, CallsAreAttributedToTheRoleAndTokenId) {
  pb::DeleteRobotRequest del;
  del.set_robot("nobody-" + random_token(""));
  expect_code(call(*stub_, del, *admin_), grpc::StatusCode::NOT_FOUND, "nobody");
  pb::RegisterRobotRequest reg;
  reg.set_name("refused");
  reg.set_urdf(kPlanarUrdf);
  expect_code(call(*stub_, reg, *reader_), grpc::StatusCode::PERMISSION_DENIED, "reader role");
  pb::ListMapsRequest list;
  expect_code(call(*stub_, list, random_token("unknown-")), grpc::StatusCode::UNAUTHENTICATED,
              "not known");

  const std::string admin_id = documented_token_id(*admin_),
                    reader_id = documented_token_id(*reader_);
  ASSERT_EQ(admin_id.size(), 19u);
  ASSERT_NE(admin_id, reader_id);
  std::string log;
  for (int i = 0; i < 100 && call_line(log = server_->log(), "ListMaps", "UNAUTHENTICATED").empty();
       ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  const std::string deleted = call_line(log, "DeleteRobot", "NOT_FOUND");
  EXPECT_THAT(deleted, HasSubstr("role=admin"));
  EXPECT_THAT(deleted, HasSubstr("token=" + admin_id));
  const std::string refused = call_line(log, "RegisterRobot", "PERMISSION_DENIED");
  EXPECT_THAT(refused, HasSubstr("role=reader"));
  EXPECT_THAT(refused, HasSubstr("token=" + reader_id));
  const std::string unknown = call_line(log, "ListMaps", "UNAUTHENTICATED");
  EXPECT_THAT(unknown, HasSubstr("role=-"));
  EXPECT_THAT(unknown, HasSubstr("token=-"));
}

// Tokens are checked before a call waits for a worker: with the one worker busy and the queue
// full, a call without a valid token is still UNAUTHENTICATED, not RESOURCE_EXHAUSTED.
TEST(AuthQueue, RefusedCallsNeverTakeAQueueSlot) {
  TempDir dir;
  const std::string admin = random_token("adm-"), reader = random_token("rdr-");
  const std::string file =
      write_file(dir, "tokens", "admin " + admin + "\nreader " + reader + "\n", 0600);
  ServerProcess server(dir, dir.file("queue.db"),
                       {"--tokens-file", file, "--threads", "1", "--heavy-threads", "1",
                        "--max-queue", "1", "--build-threads", "1"});
  auto stub = server.stub();
  auto build_request = [](int seed) {
    pb::BuildMapRequest request;
    request.set_robot("puma560");
    *request.mutable_params() = small_map(400000, seed);
    return request;
  };
  grpc::ClientContext running_context, queued_context;
  running_context.AddMetadata("authorization", "Bearer " + admin);
  queued_context.AddMetadata("authorization", "Bearer " + admin);
  auto running = stub->BuildMap(&running_context, build_request(41));
  pb::BuildMapResponse progress;
  ASSERT_TRUE(running->Read(&progress));  // the worker is busy
  auto queued = stub->BuildMap(&queued_context, build_request(42));
  pb::UpdatePayloadRequest payload;
  payload.mutable_map()->set_map_id(1);
  payload.mutable_payload()->set_mass_kg(1);
  // A valid call is refused as busy once the queue is full: by the second build, or by an
  // earlier probe that arrived first (it stays queued after its short deadline).
  grpc::Status busy;
  for (int i = 0; i < 50 && busy.error_code() != grpc::StatusCode::RESOURCE_EXHAUSTED; ++i) {
    auto probe = context(0.3);
    probe->AddMetadata("authorization", "Bearer " + reader);
    pb::UpdatePayloadResponse ignored;
    busy = stub->UpdatePayload(probe.get(), payload, &ignored);
  }
  expect_code(busy, grpc::StatusCode::RESOURCE_EXHAUSTED, "--max-queue");
  // ...while calls without a good token are answered at once, as unauthenticated.
  expect_code(call(*stub, payload), grpc::StatusCode::UNAUTHENTICATED, "missing credentials");
  expect_code(call(*stub, payload, random_token("unknown-")), grpc::StatusCode::UNAUTHENTICATED,
              "not known");
  expect_code(call(*stub, build_request(43), reader), grpc::StatusCode::PERMISSION_DENIED,
              "admin role");
  running_context.TryCancel();
  queued_context.TryCancel();
  while (running->Read(&progress)) {
  }
  while (queued->Read(&progress)) {
  }
  running->Finish();
  queued->Finish();
}

TEST(AuthOff, WithoutTokensEveryCallIsAllowedAndTheLogSaysSo) {
  TempDir dir;
  ServerProcess server(dir, dir.file("off.db"));
  EXPECT_THAT(server.log(), HasSubstr("auth mode=off"));
  pb::DeleteRobotRequest del;
  del.set_robot("ur5e");
  EXPECT_TRUE(call(*server.stub(), del).ok());
}

TEST(AuthEnvironment, TokensFromTheEnvironment) {
  TempDir dir;
  const std::string admin1 = random_token("env-admin-"), admin2 = random_token("env-admin-");
  const std::string reader = random_token("env-reader-");
  ::setenv("SAFETYMAPD_ADMIN_TOKENS", (admin1 + ", " + admin2).c_str(), 1);
  ::setenv("SAFETYMAPD_READER_TOKENS", reader.c_str(), 1);
  ServerProcess server(dir, dir.file("env.db"));
  ::unsetenv("SAFETYMAPD_ADMIN_TOKENS");
  ::unsetenv("SAFETYMAPD_READER_TOKENS");
  EXPECT_THAT(server.log(), HasSubstr("auth mode=token admin_tokens=2 reader_tokens=1"));
  auto stub = server.stub();
  pb::DeleteRobotRequest del;
  del.set_robot("ur5e");
  expect_code(call(*stub, del, reader), grpc::StatusCode::PERMISSION_DENIED,
              "needs the admin role");
  EXPECT_TRUE(call(*stub, del, admin2).ok());
  del.set_robot("panda");
  EXPECT_TRUE(call(*stub, del, admin1).ok());
  EXPECT_TRUE(call(*stub, pb::ListRobotsRequest(), reader).ok());
  expect_code(call(*stub, pb::ListRobotsRequest()), grpc::StatusCode::UNAUTHENTICATED,
              "missing credentials");
}

TEST(AuthRefusals, BadTokenSourcesStopTheServerWithoutShowingTheToken) {
  TempDir dir;
  const std::string token = random_token("secret-");
  struct Case {
    std::string text;
    mode_t mode;
    std::string message;
  };
  const std::vector<Case> cases = {
      {"admin " + token + "\n", 0640,
       "mode 0640 lets group or others access it; it holds secrets (chmod 600)"},
      {"admin " + token + "\n", 0604, "mode 0604"},
      {"writer " + token + "\n", 0600, "line 1: role 'writer' must be admin or reader"},
      {"# tokens\nadmin\n", 0600, "line 2: expected 'ROLE TOKEN'"},
      {"admin " + token + " extra\n", 0600, "line 1: expected 'ROLE TOKEN' (two words)"},
      {"reader short-" + token.substr(0, 2) + "\n", 0600,
       "line 1: a token must have at least 16 characters"},
      {"reader " + token + "\"\n", 0600, "line 1: a token must be letters, digits and -._~+/"},
      {"admin " + token + "\nreader " + token + "\n", 0600, "line 2: this token is given twice"},
      {"# nothing here\n\n", 0600, "no token in it"},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.message);
    const std::string file = write_file(dir, "tokens", c.text, c.mode);
    ServerProcess server(dir, dir.file("refused.db"), {"--tokens-file", file}, WaitFor::kNothing);
    EXPECT_EQ(server.wait(20.0), 1);
    EXPECT_THAT(server.log(), HasSubstr("start_failed"));
    EXPECT_THAT(server.log(), HasSubstr(c.message));
    EXPECT_THAT(server.log(), Not(HasSubstr(token.substr(7))));
  }
  ServerProcess missing(dir, dir.file("refused.db"), {"--tokens-file", dir.file("absent")},
                        WaitFor::kNothing);
  EXPECT_EQ(missing.wait(20.0), 1);
  EXPECT_THAT(missing.log(), HasSubstr("absent': cannot open it"));
  ::setenv("SAFETYMAPD_READER_TOKENS", (token + ",,").c_str(), 1);
  ServerProcess empty_item(dir, dir.file("refused.db"), {}, WaitFor::kNothing);
  ::unsetenv("SAFETYMAPD_READER_TOKENS");
  EXPECT_EQ(empty_item.wait(20.0), 1);
  EXPECT_THAT(empty_item.log(), HasSubstr("SAFETYMAPD_READER_TOKENS item 2: a token must be"));
  EXPECT_THAT(empty_item.log(), Not(HasSubstr(token.substr(7))));
}

// Waits until health over `channel` says SERVING (the harness probes in plaintext).
bool wait_serving(const std::shared_ptr<grpc::Channel>& channel) {
  auto stub = health::Health::NewStub(channel);
  for (int i = 0; i < 300; ++i) {
    health::HealthCheckResponse response;
    auto c = context(1.0);
    if (stub->Check(c.get(), {}, &response).ok() &&
        response.status() == health::HealthCheckResponse::SERVING)
      return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  return false;
}

std::shared_ptr<grpc::Channel> tls_channel(const ServerProcess& server, const std::string& d,
                                           bool client_certificate) {
  grpc::SslCredentialsOptions options;
  options.pem_root_certs = read_text(d + "/ca.pem");
  if (client_certificate) {
    options.pem_cert_chain = read_text(d + "/client.pem");
    options.pem_private_key = read_text(d + "/client.key");
  }
  return grpc::CreateChannel(server.address(), grpc::SslCredentials(options));
}

TEST(AuthTls, TokensOverTls) {
  TempDir dir;
  if (!make_certificates(dir)) GTEST_SKIP() << "openssl is not available";
  const std::string d = dir.path();
  const std::string admin = random_token("tls-admin-"), reader = random_token("tls-reader-");
  const std::string file =
      write_file(dir, "tokens", "admin " + admin + "\nreader " + reader + "\n", 0600);
  ServerProcess server(
      dir, dir.file("tls.db"),
      {"--tls-cert", d + "/server.pem", "--tls-key", d + "/server.key", "--tokens-file", file},
      WaitFor::kPort);
  const auto channel = tls_channel(server, d, false);
  ASSERT_TRUE(wait_serving(channel)) << server.log();
  auto stub = pb::SafetyMap::NewStub(channel);
  expect_code(call(*stub, pb::ListRobotsRequest()), grpc::StatusCode::UNAUTHENTICATED,
              "missing credentials");
  EXPECT_TRUE(call(*stub, pb::ListRobotsRequest(), reader).ok());
  pb::DeleteRobotRequest del;
  del.set_robot("ur5e");
  expect_code(call(*stub, del, reader), grpc::StatusCode::PERMISSION_DENIED,
              "needs the admin role");
  EXPECT_TRUE(call(*stub, del, admin).ok());
  // A plaintext client cannot talk to the TLS port at all.
  EXPECT_EQ(server.health_status(), health::HealthCheckResponse::UNKNOWN);
  EXPECT_EQ(call(*server.stub(), pb::ListRobotsRequest(), admin).error_code(),
            grpc::StatusCode::UNAVAILABLE);
  // The CLI over TLS.
  const std::string to = " --server " + server.address() + " --tls-ca " + d + "/ca.pem";
  CliRun r = run_cli("robots --csv" + to + " --token " + reader);
  EXPECT_EQ(r.status, 0) << r.err;
  EXPECT_THAT(r.out, HasSubstr("puma560"));
  r = run_cli("robots" + to);
  EXPECT_EQ(r.status, 1);
  EXPECT_THAT(r.err, HasSubstr("UNAUTHENTICATED"));
  const std::string log = server.log();
  EXPECT_THAT(log, HasSubstr("tls=on"));
  EXPECT_THAT(log, Not(HasSubstr("auth_without_tls")));
  EXPECT_THAT(log, Not(HasSubstr(admin)));
  EXPECT_THAT(log, Not(HasSubstr(reader)));
}

TEST(AuthTls, MutualTlsNeedsTheCertificateAndTheToken) {
  TempDir dir;
  if (!make_certificates(dir)) GTEST_SKIP() << "openssl is not available";
  const std::string d = dir.path();
  const std::string admin = random_token("mtls-admin-");
  const std::string file = write_file(dir, "tokens", "admin " + admin + "\n", 0600);
  ServerProcess server(dir, dir.file("mtls.db"),
                       {"--tls-cert", d + "/server.pem", "--tls-key", d + "/server.key",
                        "--tls-client-ca", d + "/ca.pem", "--tokens-file", file},
                       WaitFor::kPort);
  const auto with_certificate = tls_channel(server, d, true);
  ASSERT_TRUE(wait_serving(with_certificate)) << server.log();
  auto stub = pb::SafetyMap::NewStub(with_certificate);
  expect_code(call(*stub, pb::ListRobotsRequest()), grpc::StatusCode::UNAUTHENTICATED,
              "missing credentials");
  EXPECT_TRUE(call(*stub, pb::ListRobotsRequest(), admin).ok());
  // Without a client certificate the handshake fails, whatever the token.
  auto without = pb::SafetyMap::NewStub(tls_channel(server, d, false));
  EXPECT_EQ(call(*without, pb::ListRobotsRequest(), admin).error_code(),
            grpc::StatusCode::UNAVAILABLE);
  EXPECT_THAT(server.log(), HasSubstr("tls=mutual"));
}

TEST(AuthPython, TheExampleClientSendsSafetymapToken) {
  const std::string python =
      std::filesystem::exists("/usr/bin/python3") ? "/usr/bin/python3" : "python3";
  const std::string run =
      "PYTHONPATH=" + std::string(SAFETYMAP_PYTHON_STUBS_DIR) + " " + python + " ";
  if (std::system((run + "-c 'import grpc' 2>/dev/null").c_str()) != 0)
    GTEST_SKIP() << "python3-grpcio is missing";
  TempDir dir;
  const std::string admin = random_token("py-admin-");
  const std::string file = write_file(dir, "tokens", "admin " + admin + "\n", 0600);
  ServerProcess server(dir, dir.file("python.db"), {"--tokens-file", file});
  const std::string example = std::string(SAFETYMAP_SOURCE_DIR) +
                              "/client/python/safetymap_example.py --server " + server.address() +
                              " --samples 500";
  const std::string err = dir.file("python.err");
  EXPECT_NE(std::system((run + example + " >/dev/null 2>" + err).c_str()), 0);
  EXPECT_THAT(read_text(err), HasSubstr("safetymap_example: UNAUTHENTICATED: missing credentials"));
  ::setenv("SAFETYMAP_TOKEN", admin.c_str(), 1);
  const int status = std::system((run + example + " >/dev/null 2>" + err).c_str());
  ::unsetenv("SAFETYMAP_TOKEN");
  EXPECT_EQ(status, 0) << read_text(err);
  EXPECT_THAT(read_text(err), Not(HasSubstr(admin)));
}

}  // namespace
}  // namespace safetymap::testing
