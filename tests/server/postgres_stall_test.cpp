// safetymapd over a PostgreSQL that stops answering: the test cluster's postmaster and backends
// SIGSTOPped for a few seconds (connections stay open, nothing answers, not even a server-side
// statement_timeout). Health, cached robots and maps answer at once; calls that need the
// database fail UNAVAILABLE within their deadline, naming it, and are logged with the status
// their caller saw; the stall is logged once with the host, and once it ends, calls succeed.
// Every call has a deadline of a few seconds, so that a hang fails the test quickly.
#include <future>
#include <sstream>
#include <thread>

#include <gmock/gmock.h>

#include "rpc/status_name.hpp"
#include "server_harness.hpp"
#include "tests/support/postgres_server.hpp"

namespace safetymap::testing {
namespace {

using ::safetymap::test::PostgresServer;
using ::safetymap::test::shared_postgres;
using ::testing::HasSubstr;

class PostgresStall : public ::testing::Test {
 protected:
  PostgresServer& postgres_ = shared_postgres();
  const std::string database_ = postgres_.create_database();
  const std::string uri_ = postgres_.uri(database_);
  const std::string database_name_ =
      "PostgreSQL host " + postgres_.socket_dir() + " port 5432 dbname " + database_;
  TempDir dir_;
};

pb::QueryPointRequest planar_query(const std::string& robot) {
  pb::QueryPointRequest request;
  request.set_robot(robot);
  const std::vector<double> q = {0.3, 0.8};
  request.add_configurations()->mutable_joint_positions_rad()->Add(q.begin(), q.end());
  request.mutable_direction()->set_x(1);
  return request;
}

grpc::Status list_maps(pb::SafetyMap::Stub& stub, double deadline_s,
                       const std::string& request_id = "") {
  auto c = context(deadline_s);
  if (!request_id.empty()) c->AddMetadata("x-request-id", request_id);
  pb::ListMapsRequest request;
  pb::ListMapsResponse response;
  return stub.ListMaps(c.get(), request, &response);
}

// The log's call line of the call with this x-request-id; empty until it is written.
std::string call_line(const std::string& log, const std::string& request_id) {
  std::istringstream lines(log);
  for (std::string line; std::getline(lines, line);) {
    if (line.find(" call ") != std::string::npos &&
        line.find("request_id=" + request_id) != std::string::npos) {
      return line;
    }
  }
  return "";
}

// A robot and a map cached, then the cluster stopped: health, the cached query and the cached
// map answer at once while ListMaps calls wait for the database; those fail UNAVAILABLE naming
// it within their deadline (logged as such), the stall is logged once, and after SIGCONT the
// database answers again.
TEST_F(PostgresStall, CachedAnswersAndHealthGoOnAndDatabaseCallsFailInTime) {
  ServerProcess server(dir_, uri_, {"--no-shipped-robots", "--threads", "8"});
  auto stub = server.stub();
  pb::RegisterRobotRequest registration;
  registration.set_name("planar_pg");
  registration.set_urdf(kPlanarUrdf);
  pb::RegisterRobotResponse registered;
  ASSERT_TRUE(stub->RegisterRobot(context().get(), registration, &registered).ok());
  const BuildRun run = build(*stub, "planar_pg", small_map(1000, 3));
  ASSERT_TRUE(run.status.ok()) << run.status.error_message();
  pb::QueryPointResponse answer;
  ASSERT_TRUE(stub->QueryPoint(context().get(), planar_query("planar_pg"), &answer).ok());
  pb::GetMapRequest get;
  get.mutable_map()->set_map_id(run.result.map().map_id());
  pb::GetMapResponse map;
  ASSERT_TRUE(stub->GetMap(context().get(), get, &map).ok());
  ASSERT_TRUE(list_maps(*stub, 5).ok());
  // A deadline beyond statement_timeout's range (24.8 days) is clamped, not refused.
  const grpc::Status far = list_maps(*stub, 100 * 86400.0);
  ASSERT_TRUE(far.ok()) << far.error_message();

  std::optional<PostgresServer::Freeze> frozen(postgres_);
  ASSERT_GE(postgres_.frozen_processes(), 2u);  // the postmaster and at least one backend
  std::vector<std::future<grpc::Status>> waiting;
  for (int i = 0; i < 3; ++i) {
    waiting.push_back(std::async(std::launch::async, [&] { return list_maps(*stub, 3); }));
  }

  EXPECT_EQ(server.health_status(), health::HealthCheckResponse::SERVING);  // 1 s deadline
  const grpc::Status query = stub->QueryPoint(context(2).get(), planar_query("planar_pg"), &answer);
  EXPECT_TRUE(query.ok()) << rpc::status_code_name(query.error_code()) << " "
                          << query.error_message();
  const grpc::Status got = stub->GetMap(context(2).get(), get, &map);
  EXPECT_TRUE(got.ok()) << rpc::status_code_name(got.error_code()) << " " << got.error_message();
  EXPECT_EQ(map.map().map_id(), run.result.map().map_id());

  const grpc::Status listed = list_maps(*stub, 2, "stalled-list");
  EXPECT_EQ(listed.error_code(), grpc::StatusCode::UNAVAILABLE) << listed.error_message();
  EXPECT_THAT(listed.error_message(), HasSubstr(database_name_));
  pb::RegisterRobotResponse refused;
  registration.set_name("planar_finger_pg");
  registration.set_urdf(kPlanarFingerUrdf);
  const grpc::Status write = stub->RegisterRobot(context(2).get(), registration, &refused);
  EXPECT_EQ(write.error_code(), grpc::StatusCode::UNAVAILABLE) << write.error_message();
  EXPECT_THAT(write.error_message(), HasSubstr(database_name_));
  for (auto& call : waiting) {
    const grpc::Status status = call.get();
    EXPECT_EQ(status.error_code(), grpc::StatusCode::UNAVAILABLE) << status.error_message();
  }
  EXPECT_EQ(server.health_status(), health::HealthCheckResponse::SERVING);

  frozen.reset();  // SIGCONT
  EXPECT_TRUE(eventually([&] { return list_maps(*stub, 2).ok(); })) << server.log();
  // The call that failed is logged with the status its caller saw, whenever its handler ended.
  std::string line;
  EXPECT_TRUE(eventually([&] { return !(line = call_line(server.log(), "stalled-list")).empty(); }))
      << server.log();
  EXPECT_THAT(line, HasSubstr(std::string("status=") + rpc::status_code_name(listed.error_code())));
  EXPECT_TRUE(eventually([&] {
    return server.log().find("database_answering") != std::string::npos;
  })) << server.log();
  const std::string log = server.log();
  EXPECT_EQ(occurrences(log, "database_stalled"), 1u) << log;
  EXPECT_THAT(log, HasSubstr("database_stalled db=\"" + database_name_ + "\""));
  EXPECT_EQ(occurrences(log, "database_answering"), 1u) << log;
  const grpc::Status again = stub->RegisterRobot(context(5).get(), registration, &refused);
  EXPECT_TRUE(again.ok()) << again.error_message();
}

// A call without a deadline waits for a stalled database at most --db-timeout-seconds. The
// client cancels it after 10 s should the server not answer (the test then fails).
TEST_F(PostgresStall, CallsWithoutADeadlineWaitAtMostTheDatabaseTimeout) {
  ServerProcess server(dir_, uri_, {"--no-shipped-robots", "--db-timeout-seconds", "1"});
  auto stub = server.stub();
  ASSERT_TRUE(list_maps(*stub, 5).ok());
  const PostgresServer::Freeze frozen(postgres_);
  grpc::ClientContext no_deadline;
  pb::ListMapsRequest request;
  pb::ListMapsResponse response;
  std::future<grpc::Status> call = std::async(
      std::launch::async, [&] { return stub->ListMaps(&no_deadline, request, &response); });
  if (call.wait_for(std::chrono::seconds(10)) != std::future_status::ready) no_deadline.TryCancel();
  const grpc::Status status = call.get();
  EXPECT_EQ(status.error_code(), grpc::StatusCode::UNAVAILABLE) << status.error_message();
  EXPECT_THAT(status.error_message(), HasSubstr("PostgreSQL host " + postgres_.socket_dir()));
}

}  // namespace
}  // namespace safetymap::testing
