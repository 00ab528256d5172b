// safetymapd's Prometheus endpoint (--metrics-listen) against the real server: the counters
// move by exactly the calls made, histograms are consistent, cache, build and database gauges
// are there, the HTTP answers, the flag's rules; and the CLI's x-request-id in the log.
#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>

#include <map>
#include <regex>
#include <thread>

#include <gmock/gmock.h>

#include "metrics_scrape.hpp"
#include "rpc/methods.hpp"
#include "server_harness.hpp"

namespace safetymap::testing {
namespace {

using ::testing::HasSubstr;
using ::testing::StartsWith;

std::string calls(const std::string& method, const std::string& code) {
  return "safetymap_calls_total{method=\"" + method + "\",code=\"" + code + "\"}";
}

std::string histogram(const std::string& method, const std::string& part) {
  return "safetymap_call_duration_seconds_" + part + "{method=\"" + method + "\"}";
}

pb::QueryPointRequest query(int joints) {
  pb::QueryPointRequest request;
  request.set_robot("puma560");
  request.mutable_direction()->set_x(1);
  auto* q = request.add_configurations()->mutable_joint_positions_rad();
  for (int i = 0; i < joints; ++i) q->Add(0.1 * (i + 1));
  return request;
}

class Metrics : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new TempDir();
    server_ =
        new ServerProcess(*dir_, dir_->file("metrics.db"), {"--metrics-listen", "127.0.0.1:0"});
    port_ = metrics_port(server_->log());
  }
  static void TearDownTestSuite() {
    delete server_;
    delete dir_;
  }
  static TempDir* dir_;
  static ServerProcess* server_;
  static int port_;
};
TempDir* Metrics::dir_ = nullptr;
ServerProcess* Metrics::server_ = nullptr;
int Metrics::port_ = 0;

TEST_F(Metrics, CountersMoveByExactlyTheCallsMade) {
  const auto before = scrape(port_);
  auto stub = server_->stub();
  pb::QueryPointResponse response;
  for (int i = 0; i < 3; ++i)
    ASSERT_TRUE(stub->QueryPoint(context().get(), query(6), &response).ok());
  for (int i = 0; i < 2; ++i) {
    EXPECT_EQ(stub->QueryPoint(context().get(), query(5), &response).error_code(),
              grpc::StatusCode::INVALID_ARGUMENT);
  }
  pb::GetRobotRequest get;
  get.set_robot("nobody");
  pb::GetRobotResponse robot;
  EXPECT_EQ(stub->GetRobot(context().get(), get, &robot).error_code(), grpc::StatusCode::NOT_FOUND);
  const auto after = scrape(port_);

  EXPECT_EQ(value(after, calls("QueryPoint", "OK")) - value(before, calls("QueryPoint", "OK")), 3);
  EXPECT_EQ(value(after, calls("QueryPoint", "INVALID_ARGUMENT")) -
                value(before, calls("QueryPoint", "INVALID_ARGUMENT")),
            2);
  EXPECT_EQ(
      value(after, calls("GetRobot", "NOT_FOUND")) - value(before, calls("GetRobot", "NOT_FOUND")),
      1);
  EXPECT_EQ(value(after, calls("GetRobot", "OK")), value(before, calls("GetRobot", "OK")));
  EXPECT_EQ(value(after, histogram("QueryPoint", "count")) -
                value(before, histogram("QueryPoint", "count")),
            5);
  EXPECT_GT(value(after, histogram("QueryPoint", "sum")),
            value(before, histogram("QueryPoint", "sum")));
  // Every method has an OK series, even before its first call.
  EXPECT_TRUE(after.count(calls("DeleteRobot", "OK")));

  // Buckets: cumulative, +Inf equal to the count.
  double previous = 0;
  for (const char* le : {"0.0001", "0.00025", "0.0005", "0.001", "0.0025", "0.005", "0.01",
                         "0.025",  "0.05",    "0.1",    "0.25",  "0.5",    "1",     "2.5",
                         "5",      "10",      "30",     "60",    "300",    "+Inf"}) {
    const std::string key = "safetymap_call_duration_seconds_bucket{method=\"QueryPoint\",le=\"" +
                            std::string(le) + "\"}";
    ASSERT_TRUE(after.count(key)) << key;
    EXPECT_GE(after.at(key), previous) << key;
    previous = after.at(key);
  }
  EXPECT_EQ(previous, value(after, histogram("QueryPoint", "count")));

  EXPECT_GT(value(after, "process_cpu_seconds_total"), 0);
  EXPECT_GE(value(after, "process_cpu_seconds_total"), value(before, "process_cpu_seconds_total"));
  EXPECT_GT(value(after, "process_resident_memory_bytes"), 0);
  EXPECT_GT(value(after, "safetymap_database_bytes{file=\"db\"}"), 0);
  EXPECT_TRUE(after.count("safetymap_database_bytes{file=\"wal\"}"));
  // A reactor leaves the in-flight count only after its client has the answer: wait for that.
  auto settled = after;
  const auto until = Clock::now() + std::chrono::seconds(10);
  while (value(settled, "safetymap_calls_in_flight") != 0 && Clock::now() < until) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
    settled = scrape(port_);
  }
  EXPECT_EQ(value(settled, "safetymap_calls_in_flight"), 0);
}

// The series come from the service descriptor: a method added to the proto is counted too.
TEST_F(Metrics, EveryMethodOfTheServiceHasASeries) {
  const auto samples = scrape(port_);
  const google::protobuf::ServiceDescriptor& service = rpc::service_descriptor();
  for (int i = 0; i < service.method_count(); ++i) {
    const std::string& name = service.method(i)->name();
    EXPECT_TRUE(samples.count(calls(name, "OK"))) << name;
    EXPECT_TRUE(samples.count(histogram(name, "count"))) << name;
    EXPECT_TRUE(samples.count(histogram(name, "sum"))) << name;
  }
}

TEST_F(Metrics, MapCacheHitsAndBytes) {
  auto stub = server_->stub();
  const BuildRun run = build(*stub, "puma560", small_map(1000, 7));
  ASSERT_TRUE(run.status.ok()) << run.status.error_message();
  const auto before = scrape(port_);
  EXPECT_GT(value(before, "safetymap_map_cache_bytes"), 0);
  EXPECT_GE(value(before, "safetymap_map_cache_entries"), 1);
  EXPECT_EQ(value(before, "safetymap_map_cache_capacity_bytes"), 1 << 30);
  pb::GetMapRequest request;
  request.mutable_map()->set_map_id(run.result.map().map_id());
  pb::GetMapResponse map;
  for (int i = 0; i < 2; ++i) ASSERT_TRUE(stub->GetMap(context().get(), request, &map).ok());
  const auto after = scrape(port_);
  EXPECT_EQ(value(after, "safetymap_map_cache_hits_total") -
                value(before, "safetymap_map_cache_hits_total"),
            2);
  EXPECT_EQ(value(after, "safetymap_map_cache_misses_total"),
            value(before, "safetymap_map_cache_misses_total"));
}

// One map lookup per UpdatePayload call: the handler's, for the reply's size and the update
// alike (each lookup counts one hit or one miss).
TEST_F(Metrics, AnUpdatePayloadLooksItsMapUpOnce) {
  auto stub = server_->stub();
  const BuildRun run = build(*stub, "puma560", small_map(1000, 7));
  ASSERT_TRUE(run.status.ok()) << run.status.error_message();
  pb::UpdatePayloadRequest request;
  request.mutable_map()->set_map_id(run.result.map().map_id());
  request.mutable_payload()->set_mass_kg(2.5);
  request.mutable_payload()->mutable_com_m()->set_z(0.05);
  request.mutable_payload()->mutable_inertia_kgm2()->set_ixx(0.004);
  request.mutable_payload()->mutable_inertia_kgm2()->set_iyy(0.004);
  request.mutable_payload()->mutable_inertia_kgm2()->set_izz(0.004);
  pb::PointOfInterest* point = request.add_points();
  point->set_name("corner");
  point->mutable_position_m()->set_x(0.02);
  const auto before = scrape(port_);
  const auto lookups = [](const std::map<std::string, double>& samples) {
    return value(samples, "safetymap_map_cache_hits_total") +
           value(samples, "safetymap_map_cache_misses_total");
  };
  constexpr int kCalls = 3;
  for (int i = 0; i < kCalls; ++i) {
    pb::UpdatePayloadResponse reply;
    const grpc::Status status = stub->UpdatePayload(context().get(), request, &reply);
    ASSERT_TRUE(status.ok()) << status.error_message();
    ASSERT_GT(reply.cells_size(), 0);
    EXPECT_EQ(reply.cells(0).points_size(), 2);  // the tip and the corner
  }
  EXPECT_EQ(lookups(scrape(port_)) - lookups(before), kCalls);
}

TEST_F(Metrics, ARunningBuildAndItsProgress) {
  auto stub = server_->stub();
  pb::BuildMapRequest request;
  request.set_robot("puma560");
  *request.mutable_params() = small_map(300000, 99);
  request.set_threads(1);
  grpc::ClientContext c;
  auto reader = stub->BuildMap(&c, request);
  pb::BuildMapResponse message;
  ASSERT_TRUE(reader->Read(&message));  // the build has started
  const auto during = scrape(port_);
  c.TryCancel();
  while (reader->Read(&message)) {
  }
  EXPECT_EQ(reader->Finish().error_code(), grpc::StatusCode::CANCELLED);
  EXPECT_EQ(value(during, "safetymap_map_builds_in_progress"), 1);
  bool found = false;
  for (const auto& [key, v] : during) {
    if (key.rfind("safetymap_map_build_progress_ratio{", 0) == 0) {
      EXPECT_THAT(key, HasSubstr("robot=\"puma560\""));
      EXPECT_GE(v, 0);
      EXPECT_LE(v, 1);
      found = true;
    }
  }
  EXPECT_TRUE(found);
  // The cancelled build leaves the gauge (its call is logged, so it is finished by now).
  const auto until = Clock::now() + std::chrono::seconds(20);
  while (value(scrape(port_), "safetymap_map_builds_in_progress") != 0 && Clock::now() < until) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  const auto after = scrape(port_);
  EXPECT_EQ(value(after, "safetymap_map_builds_in_progress"), 0);
  EXPECT_GE(value(after, calls("BuildMap", "CANCELLED")), 1);
}

TEST_F(Metrics, HttpAnswers) {
  EXPECT_THAT(get(port_, "/"), StartsWith("HTTP/1.1 404 Not Found\r\n"));
  EXPECT_THAT(get(port_, "/metrics/x"), StartsWith("HTTP/1.1 404 Not Found\r\n"));
  EXPECT_THAT(get(port_, "/metrics?name=x"), StartsWith("HTTP/1.1 200 OK\r\n"));
  EXPECT_THAT(http(port_, "POST /metrics HTTP/1.1\r\nContent-Length: 0\r\n\r\n"),
              StartsWith("HTTP/1.1 405 Method Not Allowed\r\n"));
  EXPECT_THAT(http(port_, "nonsense\r\n\r\n"), StartsWith("HTTP/1.1 400 Bad Request\r\n"));
  EXPECT_THAT(http(port_, "GET /metrics HTTP/1.1\r\n" + std::string(9000, 'x')),
              StartsWith("HTTP/1.1 431 "));
  const std::string head = http(port_, "HEAD /metrics HTTP/1.1\r\n\r\n");
  EXPECT_THAT(head, StartsWith("HTTP/1.1 200 OK\r\n"));
  EXPECT_EQ(head.substr(head.find("\r\n\r\n") + 4), "");
  // The server still answers after all that.
  EXPECT_THAT(get(port_, "/metrics"), HasSubstr("# TYPE safetymap_calls_total counter"));
}

// Runs safetymapd with flags that must be refused; returns its exit status and log.
std::pair<int, std::string> refused(const std::vector<std::string>& flags) {
  TempDir dir;
  ServerProcess server(dir, dir.file("refused.db"), flags, WaitFor::kNothing);
  const int status = server.wait(20);
  return {status, server.log()};
}

TEST(MetricsFlag, NonLoopbackNeedsAllowRemote) {
  auto [status, log] = refused({"--metrics-listen", "0.0.0.0:9464"});
  EXPECT_EQ(status, 2);
  EXPECT_THAT(log, HasSubstr("metrics-listen: '0.0.0.0:9464' is not a loopback address"));
  EXPECT_THAT(log, HasSubstr("--metrics-allow-remote"));
  std::tie(status, log) = refused({"--metrics-listen", "example.org:9464"});
  EXPECT_EQ(status, 2);
  EXPECT_THAT(log, HasSubstr("'example.org:9464' is not a loopback address"));
  std::tie(status, log) = refused({"--metrics-listen", "127.0.0.1:http"});
  EXPECT_EQ(status, 2);
  EXPECT_THAT(
      log,
      HasSubstr("metrics-listen: '127.0.0.1:http': port 'http' must be a number from 0 to 65535"));
  std::tie(status, log) = refused({"--metrics-listen", "::1:9464"});
  EXPECT_EQ(status, 2);
  EXPECT_THAT(log, HasSubstr("an IPv6 address must be written [ADDRESS]:PORT"));
  std::tie(status, log) = refused({"--metrics-allow-remote"});
  EXPECT_EQ(status, 2);
  EXPECT_THAT(log, HasSubstr("metrics-allow-remote needs metrics-listen"));
}

TEST(MetricsFlag, PortInUseStopsTheStart) {
  TempDir dir;
  ServerProcess first(dir, dir.file("first.db"), {"--metrics-listen", "127.0.0.1:0"});
  const int port = metrics_port(first.log());
  TempDir other;
  ServerProcess second(other, other.file("second.db"),
                       {"--metrics-listen", "127.0.0.1:" + std::to_string(port)},
                       WaitFor::kNothing);
  EXPECT_EQ(second.wait(20), 1);
  EXPECT_THAT(second.log(),
              HasSubstr("metrics-listen: cannot listen on 127.0.0.1:" + std::to_string(port)));
}

TEST(MetricsFlag, OffByDefault) {
  TempDir dir;
  ServerProcess server(dir, dir.file("plain.db"));
  EXPECT_THAT(server.log(), ::testing::Not(HasSubstr("metrics_listening")));
}

// ---- request ids ------------------------------------------------------------------------

TEST(RequestId, TheCliSendsAFreshIdThatTheServerLogs) {
  TempDir dir;
  ServerProcess server(dir, dir.file("ids.db"));
  const std::regex shown(R"(\(request id ([0-9a-f]{32})\))");
  std::vector<std::string> ids;
  for (int i = 0; i < 2; ++i) {
    const CliRun r = run_cli("robots --robot nobody --server " + server.address());
    EXPECT_EQ(r.status, 1);
    std::smatch m;
    ASSERT_TRUE(std::regex_search(r.err, m, shown)) << r.err;
    ids.push_back(m[1]);
    EXPECT_THAT(server.log(), HasSubstr("status=NOT_FOUND"));
    EXPECT_THAT(server.log(), HasSubstr("request_id=" + ids.back() + " role=- token=- message="));
  }
  EXPECT_NE(ids[0], ids[1]);

  CliRun r = run_cli("robots --request-id cell-7-job-42 --server " + server.address());
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_THAT(server.log(), HasSubstr("call method=ListRobots"));
  EXPECT_THAT(server.log(), HasSubstr("request_id=cell-7-job-42"));
  r = run_cli("robots --request-id " + std::string(129, 'a') + " --server " + server.address());
  EXPECT_EQ(r.status, 2);
  EXPECT_THAT(r.err, HasSubstr("--request-id: '" + std::string(129, 'a') +
                               "' must be at most 128 characters"));
}

// Successful calls' lines are batched (docs/observability.md): a burst of calls from many
// threads still leaves one line per call, each after the failed call's line that preceded it
// on its thread, and all of them are out once the server has stopped.
TEST(RequestId, EveryCallOfABurstIsLoggedInOrder) {
  TempDir dir;
  ServerProcess server(dir, dir.file("burst.db"));
  constexpr int kThreads = 4, kCalls = 200;
  std::vector<std::thread> threads;
  for (int t = 0; t < kThreads; ++t) {
    threads.emplace_back([&server, t] {
      auto stub = server.stub();
      for (int i = 0; i < kCalls; ++i) {
        pb::GetRobotRequest get;
        get.set_robot(i % 10 == 0 ? "nobody" : "puma560");  // every tenth call fails
        pb::GetRobotResponse robot;
        grpc::ClientContext c;
        c.AddMetadata("x-request-id", "burst-" + std::to_string(t) + "-" + std::to_string(i));
        stub->GetRobot(&c, get, &robot);
      }
    });
  }
  for (std::thread& t : threads) t.join();
  ASSERT_EQ(server.stop(), 0);
  const std::string log = server.log();
  for (int t = 0; t < kThreads; ++t) {
    std::size_t previous = 0;
    for (int i = 0; i < kCalls; ++i) {
      // The id is followed by the caller's role (then the message, for a failed call).
      const std::string id = "request_id=burst-" + std::to_string(t) + "-" + std::to_string(i);
      const std::string field = id + " role=";
      const std::size_t at = log.find(field);
      ASSERT_NE(at, std::string::npos) << id;
      EXPECT_EQ(log.find(field, at + 1), std::string::npos) << id << " twice";
      EXPECT_GT(at, previous) << id << " before the call made ahead of it";
      previous = at;
    }
  }
}

}  // namespace
}  // namespace safetymap::testing
