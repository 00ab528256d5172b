// safetymapd's life: persistence across a restart, graceful shutdown with calls in flight,
// health NOT_SERVING while stopping, a config file with JSON logs, TLS with client
// certificates, and a database that cannot be opened.
#include <gmock/gmock.h>

#include "core/common/json.hpp"
#include "core/common/version.hpp"
#include "server_harness.hpp"
#include "test_certificates.hpp"
#include "tests/support/sanitized_build.hpp"

namespace safetymap::testing {
namespace {

using ::testing::HasSubstr;

pb::QueryPointRequest puma_query() {
  pb::QueryPointRequest request;
  request.set_robot("puma560");
  const std::vector<double> q = {0.3, 0.8, -1.2, 0.4, 0.9, 0.2};
  request.add_configurations()->mutable_joint_positions_rad()->Add(q.begin(), q.end());
  request.mutable_direction()->set_x(1);
  return request;
}

TEST(Lifecycle, RestartFindsEveryRobotAndMap) {
  TempDir dir;
  const std::string db = dir.file("persist.db");
  std::int64_t map_id = 0, robot_id = 0;
  std::string checksum;
  {
    ServerProcess server(dir, db);
    auto stub = server.stub();
    pb::RegisterRobotRequest reg;
    reg.set_name("planar_persist");
    reg.set_urdf(kPlanarUrdf);
    pb::RegisterRobotResponse registered;
    ASSERT_TRUE(stub->RegisterRobot(context().get(), reg, &registered).ok());
    robot_id = registered.robot().id();
    const BuildRun run = build(*stub, "puma560", small_map(2000, 21));
    ASSERT_TRUE(run.status.ok()) << run.status.error_message();
    map_id = run.result.map().map_id();
    checksum = run.result.map().checksum();
    EXPECT_EQ(server.stop(SIGTERM), 0) << server.log();
    EXPECT_THAT(server.log(), HasSubstr("registered_shipped_robots robots=puma560,panda,ur5e"));
  }
  {
    ServerProcess server(dir, db);
    auto stub = server.stub();
    pb::ListRobotsResponse robots;
    ASSERT_TRUE(stub->ListRobots(context().get(), {}, &robots).ok());
    ASSERT_EQ(robots.robots_size(), 4);
    EXPECT_EQ(robots.robots(3).id(), robot_id);
    EXPECT_EQ(robots.robots(3).name(), "planar_persist");
    EXPECT_EQ(robots.robots(0).map_count(), 1);
    pb::GetMapRequest get;
    get.mutable_map()->set_map_id(map_id);
    pb::GetMapResponse map;
    ASSERT_TRUE(stub->GetMap(context().get(), get, &map).ok());
    EXPECT_EQ(map.map().checksum(), checksum);
    const BuildRun again = build(*stub, "puma560", small_map(2000, 21));
    ASSERT_TRUE(again.status.ok());
    EXPECT_TRUE(again.result.from_cache());
    EXPECT_EQ(again.result.map().map_id(), map_id);
    // Shipped robots are registered on the first start only: a deleted one stays deleted.
    pb::DeleteRobotRequest del;
    del.set_robot("ur5e");
    pb::DeleteRobotResponse deleted;
    ASSERT_TRUE(stub->DeleteRobot(context().get(), del, &deleted).ok());
    EXPECT_EQ(server.stop(SIGINT), 0);
    EXPECT_THAT(server.log(), HasSubstr("serving db=" + db + " robots=4 maps=1"));
  }
  ServerProcess server(dir, db);
  EXPECT_THAT(server.log(), HasSubstr("robots=3 maps=1"));
}

TEST(Lifecycle, GracefulShutdownWithCallsInFlight) {
  TempDir dir;
  // The payload call below should take about a second: instrumented builds get a smaller map,
  // and the grace period leaves room for a loaded machine.
  const int payload_map_samples = kAddressSanitizedBuild ? 4000 : 50000;
  ServerProcess server(dir, dir.file("shutdown.db"),
                       {"--build-threads", "1", "--shutdown-grace", "30"});
  auto stub = server.stub();
  pb::BuildMapRequest prebuild;
  prebuild.set_robot("puma560");
  *prebuild.mutable_params() = small_map(payload_map_samples, 30);
  prebuild.set_threads(2);
  pb::BuildMapResponse message;
  {
    grpc::ClientContext c;
    auto reader = stub->BuildMap(&c, prebuild);
    while (reader->Read(&message)) {
    }
    ASSERT_TRUE(reader->Finish().ok());
  }
  const std::int64_t map_id = message.result().map().map_id();

  // In flight at SIGTERM: a long build, a payload over the whole map (about a second), a health
  // watch, and clients querying in a loop.
  pb::BuildMapRequest build_request;
  build_request.set_robot("puma560");
  *build_request.mutable_params() = small_map(200000, 31);
  grpc::ClientContext build_context;
  auto build_reader = stub->BuildMap(&build_context, build_request);
  ASSERT_TRUE(build_reader->Read(&message));

  auto health_stub = health::Health::NewStub(server.channel());
  grpc::ClientContext watch_context;
  auto watch = health_stub->Watch(&watch_context, health::HealthCheckRequest());
  health::HealthCheckResponse status;
  ASSERT_TRUE(watch->Read(&status));
  EXPECT_EQ(status.status(), health::HealthCheckResponse::SERVING);

  // Query clients: every answer is right; once SIGTERM is sent, calls may be refused
  // (UNAVAILABLE, or CANCELLED when they race with the final Shutdown).
  std::atomic<bool> stop{false}, signalled{false};
  std::atomic<int> ok{0}, refused{0}, wrong{0};
  std::mutex mutex;
  std::string wrong_codes;
  std::vector<std::thread> clients;
  for (int i = 0; i < 4; ++i) {
    clients.emplace_back([&] {
      auto s = server.stub();
      while (!stop) {
        pb::QueryPointResponse response;
        const grpc::Status st = s->QueryPoint(context(2).get(), puma_query(), &response);
        const auto code = st.error_code();
        if (st.ok() && response.results_size() == 1) {
          ++ok;
        } else if (signalled &&
                   (code == grpc::StatusCode::UNAVAILABLE || code == grpc::StatusCode::CANCELLED)) {
          ++refused;
          std::this_thread::sleep_for(std::chrono::milliseconds(20));
        } else {
          ++wrong;
          std::lock_guard lock(mutex);
          wrong_codes += std::to_string(code) + " " + st.error_message() + "; ";
        }
      }
    });
  }
  while (ok < 20) std::this_thread::sleep_for(std::chrono::milliseconds(5));

  pb::UpdatePayloadResponse payload_response;
  grpc::Status payload_status;
  Clock::time_point payload_done;
  std::thread payload_client([&] {
    pb::UpdatePayloadRequest request;
    request.mutable_map()->set_map_id(map_id);
    request.mutable_payload()->set_mass_kg(2);
    request.add_points()->mutable_position_m()->set_z(0.1);
    request.set_velocities(true);
    payload_status = server.stub()->UpdatePayload(context(60).get(), request, &payload_response);
    payload_done = Clock::now();
  });
  std::this_thread::sleep_for(std::chrono::milliseconds(150));  // the payload call is running

  const auto stopped_at = Clock::now();
  signalled = true;
  server.signal(SIGTERM);
  // The watcher sees NOT_SERVING, the build is cancelled with UNAVAILABLE.
  ASSERT_TRUE(watch->Read(&status));
  EXPECT_EQ(status.status(), health::HealthCheckResponse::NOT_SERVING);
  watch_context.TryCancel();
  while (build_reader->Read(&message)) {
  }
  const grpc::Status build_status = build_reader->Finish();
  EXPECT_EQ(build_status.error_code(), grpc::StatusCode::UNAVAILABLE);
  EXPECT_THAT(build_status.error_message(), HasSubstr("shutting down"));
  // The payload call in flight finishes within the grace period.
  payload_client.join();
  EXPECT_TRUE(payload_status.ok()) << payload_status.error_message();
  EXPECT_GT(payload_response.cells_size(), 100);

  EXPECT_EQ(server.wait(40.0), 0) << server.log();
  // It exits once the last call is done, not at the end of the grace period.
  const auto exited_at = Clock::now();
  EXPECT_GT(payload_done, stopped_at) << "the payload call was not in flight at SIGTERM";
  EXPECT_LT(std::chrono::duration<double>(exited_at - stopped_at).count(), 31.0);
  EXPECT_LT(std::chrono::duration<double>(exited_at - payload_done).count(), 3.0);
  stop = true;
  for (std::thread& t : clients) t.join();
  EXPECT_EQ(wrong, 0) << wrong_codes;
  EXPECT_GE(ok, 20);
  const std::string log = server.log();
  EXPECT_THAT(log, HasSubstr("shutting_down signal=SIGTERM builds_cancelled=1"));
  EXPECT_THAT(log, HasSubstr("stopped shutdown_s="));

  // Nothing of the cancelled build was stored.
  ServerProcess again(dir, dir.file("shutdown.db"));
  pb::ListMapsResponse maps;
  ASSERT_TRUE(again.stub()->ListMaps(context().get(), {}, &maps).ok());
  EXPECT_EQ(maps.maps_size(), 1);
}

TEST(Lifecycle, ConfigFileAndJsonLogs) {
  TempDir dir;
  const std::string config = dir.file("safetymapd.json");
  std::ofstream(config)
      << R"({"log-format": "json", "max-batch": 2, "reflection": false, "threads": 2})";
  ServerProcess server(dir, dir.file("config.db"), {"--config", config});
  pb::QueryPointRequest request = puma_query();
  request.add_configurations()->CopyFrom(request.configurations(0));
  request.add_configurations()->CopyFrom(request.configurations(0));
  pb::QueryPointResponse response;
  const grpc::Status status = server.stub()->QueryPoint(context().get(), request, &response);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_THAT(status.error_message(), HasSubstr("(--max-batch)"));
  EXPECT_EQ(server.stop(), 0);

  std::istringstream lines(server.log());
  std::string line;
  int calls = 0;
  while (std::getline(lines, line)) {
    const Json o = parse_json(line, "log line");  // every line is JSON
    ASSERT_TRUE(o.is_object()) << line;
    ASSERT_TRUE(o.contains("time") && o.contains("level") && o.contains("event")) << line;
    if (o.at("event").get<std::string>() != "call") continue;
    ++calls;
    EXPECT_EQ(o.at("method").get<std::string>(), "QueryPoint");
    EXPECT_THAT(o.at("peer").get<std::string>(), HasSubstr("127.0.0.1"));
    EXPECT_EQ(o.at("status").get<std::string>(), "RESOURCE_EXHAUSTED");
    EXPECT_TRUE(o.at("latency_ms").is_number());
  }
  EXPECT_EQ(calls, 1);
}

TEST(Lifecycle, BadSettingsAndAnUnopenableDatabaseExitNonZero) {
  TempDir dir;
  ServerProcess bad_db(dir, dir.file("missing/dir/x.db"), {}, WaitFor::kNothing);
  EXPECT_EQ(bad_db.wait(20.0), 1);
  EXPECT_THAT(bad_db.log(), HasSubstr("database_failed"));
  ServerProcess bad_flag(dir, dir.file("x.db"), {"--log-format", "xml"}, WaitFor::kNothing);
  EXPECT_EQ(bad_flag.wait(20.0), 2);
  EXPECT_THAT(bad_flag.log(), HasSubstr("log-format: 'xml' must be text or json"));
}

TEST(Lifecycle, VersionAndHelpExitZeroOnStdout) {
  CliRun r = run_cli("--version", kServerBinary);
  EXPECT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(r.out, std::string("safetymapd ") + kVersion + "\n");
  r = run_cli("--help", kServerBinary);
  EXPECT_EQ(r.status, 0) << r.err;
  EXPECT_THAT(r.out, ::testing::StartsWith("usage: safetymapd"));
  EXPECT_THAT(r.out, HasSubstr("  --threads VALUE\n"));
  EXPECT_THAT(r.out, HasSubstr("  --version\n"));
}

TEST(Lifecycle, MutualTls) {
  TempDir dir;
  if (!make_certificates(dir)) GTEST_SKIP() << "openssl is not available";
  const std::string d = dir.path();
  ServerProcess server(dir, dir.file("tls.db"),
                       {"--tls-cert", d + "/server.pem", "--tls-key", d + "/server.key",
                        "--tls-client-ca", d + "/ca.pem"},
                       WaitFor::kPort);
  const std::string to = " --server " + server.address() + " --deadline 5";
  CliRun r;
  for (int i = 0; i < 100; ++i) {  // until the database is open
    r = run_cli("health" + to + " --tls-ca " + d + "/ca.pem --tls-cert " + d +
                "/client.pem --tls-key " + d + "/client.key");
    if (r.status == 0) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  EXPECT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(r.out, "SERVING\n");
  r = run_cli("robots" + to + " --tls-ca " + d + "/ca.pem --tls-cert " + d +
              "/client.pem --tls-key " + d + "/client.key --csv");
  EXPECT_EQ(r.status, 0) << r.err;
  EXPECT_THAT(r.out, HasSubstr("puma560"));
  r = run_cli("health" + to + " --tls-ca " + d + "/ca.pem");  // no client certificate
  EXPECT_EQ(r.status, 1);
  r = run_cli("health" + to);  // plaintext
  EXPECT_EQ(r.status, 1);
  r = run_cli("robots" + to);  // plaintext: gRPC says only "Socket closed"; the CLI hints at TLS
  EXPECT_EQ(r.status, 1);
  EXPECT_THAT(r.err, HasSubstr("UNAVAILABLE: "));
  EXPECT_THAT(r.err, HasSubstr("; hint: the server at " + server.address() +
                               " closed the connection, as a TLS server does to a plain-text "
                               "client: if it uses TLS, add --tls"));
  EXPECT_THAT(server.log(), HasSubstr("tls=mutual"));
  // And the other way round: TLS at a plain-text server.
  TempDir plain_dir;
  ServerProcess plain(plain_dir, plain_dir.file("plain.db"));
  r = run_cli("robots --server " + plain.address() + " --deadline 5 --tls-ca " + d + "/ca.pem");
  EXPECT_EQ(r.status, 1);
  EXPECT_THAT(r.err, HasSubstr("; hint: the TLS handshake with " + plain.address() +
                               " failed: if the server does not use TLS, drop --tls"))
      << r.err;
}

}  // namespace
}  // namespace safetymap::testing
