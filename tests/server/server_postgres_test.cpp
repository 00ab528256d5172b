// safetymapd over PostgreSQL (--db postgresql://...), against the test binary's private cluster:
// persistence across a restart, two replicas over one database seeing each other's writes, and
// the password rules (never in a log, an error or /metrics); and `sqlite:FILE`, the other
// spelling of the default backend.
#include <sys/stat.h>

#include <fstream>

#include <gmock/gmock.h>

#include <thread>

#include "metrics_scrape.hpp"
#include "server_harness.hpp"
#include "tests/support/postgres_server.hpp"

namespace safetymap::testing {
namespace {

using ::safetymap::test::PostgresServer;
using ::safetymap::test::shared_postgres;
using ::testing::HasSubstr;
using ::testing::Not;

class ServerPostgres : public ::testing::Test {
 protected:
  PostgresServer& postgres_ = shared_postgres();
  const std::string database_ = postgres_.create_database();
  const std::string uri_ = postgres_.uri(database_);
  TempDir dir_;
};

grpc::Status register_planar(pb::SafetyMap::Stub& stub, const std::string& name,
                             pb::RegisterRobotResponse* registered,
                             const std::string& urdf = kPlanarUrdf) {
  pb::RegisterRobotRequest request;
  request.set_name(name);
  request.set_urdf(urdf);
  return stub.RegisterRobot(context().get(), request, registered);
}

grpc::Status get_robot(pb::SafetyMap::Stub& stub, const std::string& robot) {
  pb::GetRobotRequest request;
  request.set_robot(robot);
  pb::GetRobotResponse response;
  return stub.GetRobot(context().get(), request, &response);
}

TEST_F(ServerPostgres, RestartFindsTheRobotAndTheMapAgain) {
  std::int64_t robot_id = 0, map_id = 0;
  std::string checksum;
  {
    ServerProcess server(dir_, uri_);
    auto stub = server.stub();
    pb::RegisterRobotResponse registered;
    ASSERT_TRUE(register_planar(*stub, "planar_pg", &registered).ok());
    robot_id = registered.robot().id();
    const BuildRun run = build(*stub, "planar_pg", small_map(2000, 5));
    ASSERT_TRUE(run.status.ok()) << run.status.error_message();
    EXPECT_FALSE(run.result.from_cache());
    map_id = run.result.map().map_id();
    checksum = run.result.map().checksum();
    EXPECT_EQ(server.stop(SIGTERM), 0) << server.log();
    EXPECT_THAT(server.log(), HasSubstr("registered_shipped_robots robots=puma560,panda,ur5e"));
    EXPECT_THAT(server.log(), HasSubstr("serving db=\"" + uri_ + "\" robots=3 maps=0"));
  }
  EXPECT_EQ(postgres_.query_int(database_, "SELECT count(*) FROM maps"), 1);
  ServerProcess server(dir_, uri_);
  auto stub = server.stub();
  pb::GetMapRequest get;
  get.mutable_map()->set_map_id(map_id);
  pb::GetMapResponse map;
  ASSERT_TRUE(stub->GetMap(context().get(), get, &map).ok());
  EXPECT_EQ(map.map().checksum(), checksum);
  const BuildRun again = build(*stub, "planar_pg", small_map(2000, 5));
  ASSERT_TRUE(again.status.ok()) << again.status.error_message();
  EXPECT_TRUE(again.result.from_cache());
  EXPECT_EQ(again.result.map().map_id(), map_id);
  EXPECT_EQ(get_robot(*stub, std::to_string(robot_id)).error_code(), grpc::StatusCode::OK);
  EXPECT_EQ(server.stop(SIGTERM), 0);  // the serving line follows SERVING: read the log after
  EXPECT_THAT(server.log(), HasSubstr("robots=4 maps=1"));
  EXPECT_THAT(server.log(), Not(HasSubstr("registered_shipped_robots")));  // not new any more
}

// Two replicas over one database (a keyword DSN for one, the URI for the other): a robot
// registered on A is found on B; once B has looked it up, a delete on A reaches B's cache (a
// notification), and a map built on A is answered from the store on B.
TEST_F(ServerPostgres, TwoReplicasSeeEachOthersWrites) {
  ServerProcess a(dir_, uri_);
  ServerProcess b(dir_, postgres_.dsn(database_));
  auto on_a = a.stub();
  auto on_b = b.stub();
  pb::RegisterRobotResponse registered;
  ASSERT_TRUE(register_planar(*on_a, "shared_arm", &registered).ok());
  ASSERT_EQ(get_robot(*on_b, "shared_arm").error_code(), grpc::StatusCode::OK);

  const BuildRun built = build(*on_a, "shared_arm", small_map(1000, 3));
  ASSERT_TRUE(built.status.ok()) << built.status.error_message();
  const BuildRun found = build(*on_b, "shared_arm", small_map(1000, 3));
  ASSERT_TRUE(found.status.ok()) << found.status.error_message();
  EXPECT_TRUE(found.result.from_cache());
  EXPECT_EQ(found.result.map().map_id(), built.result.map().map_id());
  EXPECT_EQ(found.result.map().checksum(), built.result.map().checksum());

  pb::DeleteRobotRequest del;
  del.set_robot("shared_arm");
  pb::DeleteRobotResponse deleted;
  ASSERT_TRUE(on_a->DeleteRobot(context().get(), del, &deleted).ok());
  // The notification is asynchronous: bounded wait for B to answer NOT_FOUND.
  const auto until = Clock::now() + std::chrono::seconds(10);
  grpc::StatusCode code = grpc::StatusCode::OK;
  while ((code = get_robot(*on_b, "shared_arm").error_code()) == grpc::StatusCode::OK &&
         Clock::now() < until) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  EXPECT_EQ(code, grpc::StatusCode::NOT_FOUND) << b.log();
  pb::GetMapRequest get;
  get.mutable_map()->set_map_id(built.result.map().map_id());
  pb::GetMapResponse map;
  EXPECT_EQ(on_b->GetMap(context().get(), get, &map).error_code(), grpc::StatusCode::NOT_FOUND);
}

// Two replicas asked for the same new map at once build it once: the one that claims it builds,
// the other waits for the claim and answers from the store (from_cache). Without the claim both
// would build and neither would say from_cache.
TEST_F(ServerPostgres, ConcurrentIdenticalBuildsOnTwoReplicasBuildOnce) {
  ServerProcess a(dir_, uri_);
  ServerProcess b(dir_, uri_);
  auto on_a = a.stub();
  auto on_b = b.stub();
  const pb::MapParameters params = small_map(60000, 11);  // about a second to build
  BuildRun from_a, from_b;
  std::thread ta([&] { from_a = build(*on_a, "puma560", params); });
  std::thread tb([&] { from_b = build(*on_b, "puma560", params); });
  ta.join();
  tb.join();
  ASSERT_TRUE(from_a.status.ok()) << from_a.status.error_message();
  ASSERT_TRUE(from_b.status.ok()) << from_b.status.error_message();
  EXPECT_EQ(from_a.result.map().map_id(), from_b.result.map().map_id());
  EXPECT_EQ(from_a.result.map().checksum(), from_b.result.map().checksum());
  EXPECT_NE(from_a.result.from_cache(), from_b.result.from_cache()) << "exactly one replica builds";
  EXPECT_EQ(postgres_.query_int(database_, "SELECT count(*) FROM maps"), 1);
}

// A password in the DSN shows as *** in every log line and never in /metrics; one from
// --db-password-file never shows at all. An unreachable database is named, its password not.
TEST_F(ServerPostgres, PasswordsNeverShow) {
  const std::string password_file = dir_.file("db-password");
  std::ofstream(password_file) << "hunter3-from-file\n";
  ASSERT_EQ(chmod(password_file.c_str(), 0600), 0);
  {
    // The test cluster trusts local logins, so the passwords are sent but not needed.
    ServerProcess server(dir_, postgres_.dsn(database_) + " password=hunter2",
                         {"--db-password-file", password_file, "--metrics-listen", "127.0.0.1:0"});
    const std::string metrics = get(metrics_port(server.log()), "/metrics");
    EXPECT_THAT(metrics, HasSubstr("safetymap_"));
    EXPECT_THAT(metrics, Not(HasSubstr("hunter")));
    EXPECT_EQ(server.stop(SIGTERM), 0);
    EXPECT_THAT(server.log(),
                HasSubstr("serving db=\"" + postgres_.dsn(database_) + " password=***\" robots=3"));
    EXPECT_THAT(server.log(), Not(HasSubstr("hunter")));
  }
  const std::string nowhere = postgres_.socket_dir() + "/nowhere";
  ServerProcess unreachable(dir_, "host=" + nowhere + " port=5999 dbname=plant password=hunter2",
                            {"--db-password-file", password_file}, WaitFor::kNothing);
  EXPECT_EQ(unreachable.wait(20.0), 1);
  EXPECT_THAT(unreachable.log(), HasSubstr("database_failed"));
  EXPECT_THAT(unreachable.log(), HasSubstr("cannot connect to PostgreSQL host " + nowhere +
                                           " port 5999 dbname plant"));
  EXPECT_THAT(unreachable.log(), Not(HasSubstr("hunter")));

  std::ofstream(password_file) << "hunter3-from-file\n";
  ASSERT_EQ(chmod(password_file.c_str(), 0644), 0);
  ServerProcess readable(dir_, uri_, {"--db-password-file", password_file}, WaitFor::kNothing);
  EXPECT_EQ(readable.wait(20.0), 1);
  EXPECT_THAT(readable.log(), HasSubstr("--db-password-file '" + password_file +
                                        "': mode 0644 lets group or others access it"));
  EXPECT_THAT(readable.log(), Not(HasSubstr("hunter")));
}

// A replica killed (SIGKILL, by its testing fault hook) after the first blob of a map leaves no
// partial map: PostgreSQL rolls the transaction back; the next build stores it whole.
TEST_F(ServerPostgres, ReplicaKilledMidBuildLeavesNoPartialMap) {
  // Writes: 1 the robot; 2 the map row; 3 its first blob (the kill).
  setenv("SAFETYMAPD_TESTING_KILL_AFTER_WRITES", "3", 1);
  ServerProcess dying(dir_, uri_, {"--testing-fault-injection", "--no-shipped-robots"});
  unsetenv("SAFETYMAPD_TESTING_KILL_AFTER_WRITES");
  auto stub = dying.stub();
  pb::RegisterRobotResponse registered;
  ASSERT_TRUE(register_planar(*stub, "planar_pg", &registered).ok());
  EXPECT_FALSE(build(*stub, "planar_pg", small_map(2000, 5)).status.ok());
  EXPECT_EQ(dying.wait(20.0), 128 + SIGKILL);
  EXPECT_THAT(dying.log(), HasSubstr("testing_fault_kill write=3 step=\"insert map blob\""));
  EXPECT_EQ(postgres_.query_int(database_, "SELECT count(*) FROM maps"), 0);
  EXPECT_EQ(postgres_.query_int(database_, "SELECT count(*) FROM map_blobs"), 0);

  ServerProcess server(dir_, uri_, {"--no-shipped-robots"});
  auto again = server.stub();
  const BuildRun run = build(*again, "planar_pg", small_map(2000, 5));
  ASSERT_TRUE(run.status.ok()) << run.status.error_message();
  EXPECT_FALSE(run.result.from_cache());
  EXPECT_EQ(postgres_.query_int(database_, "SELECT count(*) FROM maps"), 1);
}

pb::QueryPointRequest planar_query(const std::string& robot) {
  pb::QueryPointRequest request;
  request.set_robot(robot);
  const std::vector<double> q = {0.3, 0.8};
  request.add_configurations()->mutable_joint_positions_rad()->Add(q.begin(), q.end());
  request.mutable_direction()->set_x(1);
  return request;
}

// The database goes away (pg_ctl stop -m immediate) and comes back: queries of a robot the
// replica has cached go on being answered, a write gets UNAVAILABLE naming the database, and
// once the server is back the replica reconnects by itself.
TEST_F(ServerPostgres, OutageKeepsCachedQueriesAndTheReplicaReconnects) {
  ServerProcess server(dir_, uri_, {"--no-shipped-robots"});
  auto stub = server.stub();
  pb::RegisterRobotResponse registered;
  ASSERT_TRUE(register_planar(*stub, "planar_pg", &registered).ok());
  pb::QueryPointResponse answer;
  ASSERT_TRUE(stub->QueryPoint(context().get(), planar_query("planar_pg"), &answer).ok());

  struct Restart {  // the cluster comes back even when an assertion below fails
    PostgresServer& postgres;
    ~Restart() {
      if (!running) postgres.start();
    }
    bool running = false;
  } restart{postgres_};
  postgres_.stop("immediate");
  for (int i = 0; i < 3; ++i) {
    const grpc::Status cached =
        stub->QueryPoint(context().get(), planar_query("planar_pg"), &answer);
    EXPECT_TRUE(cached.ok()) << cached.error_message();
  }
  pb::RegisterRobotResponse refused;
  const grpc::Status write = register_planar(*stub, "other_pg", &refused, kPlanarFingerUrdf);
  EXPECT_EQ(write.error_code(), grpc::StatusCode::UNAVAILABLE);
  EXPECT_THAT(write.error_message(), HasSubstr("PostgreSQL host " + postgres_.socket_dir() +
                                               " port 5432 dbname " + database_));
  EXPECT_EQ(server.health_status(), health::HealthCheckResponse::SERVING);

  postgres_.start();
  restart.running = true;
  grpc::Status again;
  const auto until = Clock::now() + std::chrono::seconds(20);  // bounded wait
  do {
    pb::RegisterRobotResponse ok;
    again = register_planar(*stub, "other_pg", &ok, kPlanarFingerUrdf);
  } while (!again.ok() && Clock::now() < until);
  EXPECT_TRUE(again.ok()) << again.error_message();
  ASSERT_TRUE(stub->QueryPoint(context().get(), planar_query("planar_pg"), &answer).ok());
  EXPECT_EQ(postgres_.query_int(database_, "SELECT count(*) FROM robots"), 2);
}

TEST_F(ServerPostgres, SizeLimitIsRefusedForPostgres) {
  ServerProcess server(dir_, uri_, {"--db-max-bytes", "1000000"}, WaitFor::kNothing);
  EXPECT_EQ(server.wait(20.0), 1);
  EXPECT_THAT(server.log(), HasSubstr("--db-max-bytes: a size limit applies to SQLite files only"));
}

TEST(ServerDbSelection, SqlitePrefixNamesAFile) {
  TempDir dir;
  const std::string file = dir.file("prefixed.db");
  ServerProcess server(dir, "sqlite:" + file, {"--metrics-listen", "127.0.0.1:0"});
  EXPECT_TRUE(std::filesystem::exists(file));
  // The size of the file itself (the metric reads the path, not the --db value).
  const auto samples = scrape(metrics_port(server.log()));
  ASSERT_TRUE(samples.contains("safetymap_database_bytes{file=\"db\"}"));
  EXPECT_GT(samples.at("safetymap_database_bytes{file=\"db\"}"), 0);
  EXPECT_EQ(server.stop(SIGTERM), 0);
  EXPECT_THAT(server.log(), HasSubstr("serving db=" + file + " robots=3"));
}

}  // namespace
}  // namespace safetymap::testing
