// safetymapd over PostgreSQL (--db postgresql://...), against the test binary's private cluster:
// persistence across a restart, two replicas over one database seeing each other's writes and
// building a map once, outages (health, cached answers, the cache check after a reconnect, a
// build cut off), a replica restarting under load, and the password rules (never in a log, an
// error or /metrics); and `sqlite:FILE`, the other spelling of the default backend.
#include <sys/stat.h>

#include <atomic>
#include <fstream>
#include <map>
#include <mutex>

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

  // The same URDF under a further name on A: B answers to it at once, and its cached record
  // lists it once the notification arrives (bounded wait).
  pb::RegisterRobotResponse renamed;
  ASSERT_TRUE(register_planar(*on_a, "shared_cell", &renamed).ok());
  ASSERT_EQ(renamed.robot().id(), registered.robot().id());
  ASSERT_EQ(get_robot(*on_b, "shared_cell").error_code(), grpc::StatusCode::OK);
  const auto named_until = Clock::now() + std::chrono::seconds(10);
  bool listed = false;
  while (!listed && Clock::now() < named_until) {
    pb::GetRobotRequest request;
    request.set_robot("shared_arm");
    pb::GetRobotResponse reply;
    listed = on_b->GetRobot(context().get(), request, &reply).ok() &&
             reply.robot().other_names_size() == 1 && reply.robot().other_names(0) == "shared_cell";
    if (!listed) std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  EXPECT_TRUE(listed) << b.log();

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
  // The waiting replica streamed the builder's progress (published with its claim) before the
  // result: at least the claim's start, each fraction within 0 to 1.
  const BuildRun& waiter = from_a.result.from_cache() ? from_a : from_b;
  ASSERT_GE(waiter.messages.size(), 2u);
  for (std::size_t i = 0; i + 1 < waiter.messages.size(); ++i) {
    const pb::BuildMapResponse& message = waiter.messages[i];
    ASSERT_TRUE(message.has_progress()) << i;
    EXPECT_EQ(message.progress().phase(), pb::BUILD_PHASE_SAMPLING);
    EXPECT_GE(message.progress().fraction(), 0.0);
    EXPECT_LE(message.progress().fraction(), 1.0);
  }
  EXPECT_TRUE(waiter.messages.back().has_result());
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

// The cluster comes back after a test that stopped it, even when an assertion fails.
struct RestartOnExit {
  PostgresServer& postgres;
  bool running = true;
  void stop() {
    postgres.stop("immediate");
    running = false;
  }
  void start() {
    postgres.start();
    running = true;
  }
  ~RestartOnExit() {
    if (!running) postgres.start();
  }
};

// While the database is unreachable, a replica with a cached robot stays SERVING (it answers
// queries of it); one with nothing cached says NOT_SERVING for the service (readiness) but
// SERVING for the server as a whole (liveness: it is alive and reconnects by itself), and
// SERVING again once reconnected.
TEST_F(ServerPostgres, HealthIsNotServingOnlyWhenNothingCachedCanBeAnswered) {
  const std::string service = "safetymap.v1.SafetyMap";
  ServerProcess cached(dir_, uri_, {"--no-shipped-robots"});
  ServerProcess empty(dir_, uri_, {"--no-shipped-robots"});
  auto on_cached = cached.stub();
  auto on_empty = empty.stub();
  pb::RegisterRobotResponse registered;
  ASSERT_TRUE(register_planar(*on_cached, "planar_pg", &registered).ok());
  pb::QueryPointResponse answer;
  ASSERT_TRUE(on_cached->QueryPoint(context().get(), planar_query("planar_pg"), &answer).ok());

  RestartOnExit outage{postgres_};
  outage.stop();
  EXPECT_TRUE(eventually([&] {
    return empty.health_status(service) == health::HealthCheckResponse::NOT_SERVING;
  })) << empty.log();
  EXPECT_EQ(empty.health_status(), health::HealthCheckResponse::SERVING);
  EXPECT_THAT(empty.log(), HasSubstr("database_unreachable db=\"" + uri_ +
                                     "\" service_health=NOT_SERVING note=\"nothing cached"));
  EXPECT_TRUE(
      eventually([&] { return cached.log().find("database_unreachable") != std::string::npos; }));
  EXPECT_THAT(cached.log(), HasSubstr("service_health=SERVING"));
  EXPECT_EQ(cached.health_status(service), health::HealthCheckResponse::SERVING);
  EXPECT_TRUE(on_cached->QueryPoint(context().get(), planar_query("planar_pg"), &answer).ok());
  const grpc::Status miss =
      on_empty->QueryPoint(context().get(), planar_query("planar_pg"), &answer);
  EXPECT_EQ(miss.error_code(), grpc::StatusCode::UNAVAILABLE) << miss.error_message();
  EXPECT_THAT(miss.error_message(), HasSubstr("dbname " + database_));

  outage.start();
  EXPECT_TRUE(eventually([&] {
    return empty.health_status(service) == health::HealthCheckResponse::SERVING;
  })) << empty.log();
  EXPECT_TRUE(on_empty->QueryPoint(context().get(), planar_query("planar_pg"), &answer).ok());
  EXPECT_EQ(cached.health_status(service), health::HealthCheckResponse::SERVING);
}

double robot_store_reads(const ServerProcess& server) {
  const auto samples = scrape(metrics_port(server.log()));
  const auto it = samples.find("safetymap_robot_store_reads_total");
  return it == samples.end() ? -1 : it->second;
}

// Replica B caches robots X and Y and a map of X; its connections are cut and it cannot log in
// while A deletes X and registers Z. Once B is back, it checks its cache against the database
// (notifications are not replayed): X and its map are gone, Y answers from memory without a
// store read, Z is found.
TEST_F(ServerPostgres, AReconnectedReplicaDropsOnlyWhatChangedWhileAway) {
  const std::string role = database_ + "_b";
  postgres_.execute("postgres", "CREATE ROLE " + role + " LOGIN SUPERUSER");
  ServerProcess a(dir_, uri_, {"--no-shipped-robots"});
  ServerProcess b(
      dir_, "host=" + postgres_.socket_dir() + " port=5432 dbname=" + database_ + " user=" + role,
      {"--no-shipped-robots", "--metrics-listen", "127.0.0.1:0"});
  auto on_a = a.stub();
  auto on_b = b.stub();
  pb::RegisterRobotResponse x, y;
  ASSERT_TRUE(register_planar(*on_a, "arm_x", &x).ok());
  ASSERT_TRUE(register_planar(*on_a, "arm_y", &y, kPlanarFingerUrdf).ok());
  const BuildRun map_x = build(*on_a, "arm_x", small_map(1000, 3));
  ASSERT_TRUE(map_x.status.ok()) << map_x.status.error_message();
  pb::QueryPointResponse answer;
  ASSERT_EQ(get_robot(*on_b, "arm_x").error_code(), grpc::StatusCode::OK);
  pb::QueryPointRequest query_y = planar_query("arm_y");
  query_y.mutable_configurations(0)->add_joint_positions_rad(0.1);  // the finger joint
  ASSERT_TRUE(on_b->QueryPoint(context().get(), query_y, &answer).ok());
  pb::GetMapRequest get_x;
  get_x.mutable_map()->set_map_id(map_x.result.map().map_id());
  pb::GetMapResponse got;
  ASSERT_TRUE(on_b->GetMap(context().get(), get_x, &got).ok());
  const double reads = robot_store_reads(b);
  EXPECT_EQ(reads, 2);  // X and Y, once each

  postgres_.execute("postgres", "ALTER ROLE " + role + " NOLOGIN");
  postgres_.execute(
      "postgres",
      "SELECT pg_terminate_backend(pid, 10000) FROM pg_stat_activity WHERE usename = '" + role +
          "'");
  EXPECT_TRUE(eventually([&] { return b.log().find("database_unreachable") != std::string::npos; }))
      << b.log();
  pb::DeleteRobotRequest del;
  del.set_robot("arm_x");
  pb::DeleteRobotResponse deleted;
  ASSERT_TRUE(on_a->DeleteRobot(context().get(), del, &deleted).ok());
  pb::RegisterRobotResponse z;
  pb::RegisterRobotRequest register_z;
  register_z.set_name("arm_z");
  register_z.set_urdf(kPlanarUrdf);
  register_z.set_tip_link("l1");  // other content than X's
  ASSERT_TRUE(on_a->RegisterRobot(context().get(), register_z, &z).ok());
  const pb::QueryPointRequest query_x = planar_query("arm_x");
  EXPECT_TRUE(on_b->QueryPoint(context().get(), query_x, &answer).ok());  // still cached

  postgres_.execute("postgres", "ALTER ROLE " + role + " LOGIN");
  EXPECT_TRUE(eventually([&] { return b.log().find("cache_checked") != std::string::npos; }))
      << b.log();
  EXPECT_THAT(b.log(),
              HasSubstr("cache_checked robots_kept=1 robots_dropped=1 maps_kept=0 maps_dropped=1"));
  EXPECT_EQ(on_b->QueryPoint(context().get(), query_x, &answer).error_code(),
            grpc::StatusCode::NOT_FOUND);
  EXPECT_EQ(get_robot(*on_b, "arm_x").error_code(), grpc::StatusCode::NOT_FOUND);
  EXPECT_EQ(on_b->GetMap(context().get(), get_x, &got).error_code(), grpc::StatusCode::NOT_FOUND);
  ASSERT_TRUE(on_b->QueryPoint(context().get(), query_y, &answer).ok());
  EXPECT_EQ(robot_store_reads(b), reads);  // Y from memory
  EXPECT_EQ(get_robot(*on_b, "arm_z").error_code(), grpc::StatusCode::OK);
  EXPECT_EQ(robot_store_reads(b), reads + 1);  // Z read now
  EXPECT_EQ(b.health_status(), health::HealthCheckResponse::SERVING);
}

// The database stops (-m immediate) while a replica builds a map: queries of its cached robot
// and map go on being answered, the build fails with UNAVAILABLE naming the database and stores
// nothing, and once the database is back the replica reconnects by itself.
TEST_F(ServerPostgres, AnOutageDuringABuildFailsItCleanly) {
  ServerProcess server(dir_, uri_);
  auto stub = server.stub();
  const BuildRun small = build(*stub, "puma560", small_map(1000, 2));
  ASSERT_TRUE(small.status.ok()) << small.status.error_message();
  pb::QueryPointResponse answer;
  pb::QueryPointRequest query;
  query.set_robot("puma560");
  const std::vector<double> q = {0.1, -0.5, 0.4, 0.2, 0.3, 0.1};
  query.add_configurations()->mutable_joint_positions_rad()->Add(q.begin(), q.end());
  query.mutable_direction()->set_x(1);
  ASSERT_TRUE(stub->QueryPoint(context().get(), query, &answer).ok());
  pb::GetMapRequest get_small;
  get_small.mutable_map()->set_map_id(small.result.map().map_id());
  pb::GetMapResponse got;

  pb::BuildMapRequest request;
  request.set_robot("puma560");
  *request.mutable_params() = small_map(60000, 7);  // about a second to build
  auto build_context = context(60);
  auto reader = stub->BuildMap(build_context.get(), request);
  pb::BuildMapResponse first;
  ASSERT_TRUE(reader->Read(&first));
  EXPECT_TRUE(first.has_progress());
  RestartOnExit outage{postgres_};
  outage.stop();
  for (int i = 0; i < 3; ++i) {
    const grpc::Status queried = stub->QueryPoint(context().get(), query, &answer);
    EXPECT_TRUE(queried.ok()) << queried.error_message();
    const grpc::Status map = stub->GetMap(context().get(), get_small, &got);
    EXPECT_TRUE(map.ok()) << map.error_message();
    EXPECT_EQ(got.map().checksum(), small.result.map().checksum());
  }
  pb::BuildMapResponse message;
  while (reader->Read(&message)) EXPECT_FALSE(message.has_result());
  const grpc::Status failed = reader->Finish();
  EXPECT_EQ(failed.error_code(), grpc::StatusCode::UNAVAILABLE) << failed.error_message();
  EXPECT_THAT(failed.error_message(), HasSubstr("PostgreSQL host " + postgres_.socket_dir() +
                                                " port 5432 dbname " + database_));
  EXPECT_EQ(server.health_status(), health::HealthCheckResponse::SERVING);

  outage.start();
  EXPECT_TRUE(eventually([&] { return occurrences(server.log(), "cache_checked") >= 1; }))
      << server.log();
  EXPECT_EQ(postgres_.query_int(database_, "SELECT count(*) FROM maps"), 1);
  EXPECT_EQ(postgres_.query_int(database_, "SELECT count(*) FROM map_blobs WHERE map_id <> " +
                                               std::to_string(small.result.map().map_id())),
            0);
  EXPECT_EQ(get_robot(*stub, "panda").error_code(), grpc::StatusCode::OK);  // reads the store
}

// A channel that reconnects within 0.2 s (gRPC's default backoff starts at 1 s).
std::unique_ptr<pb::SafetyMap::Stub> quickly_reconnecting_stub(const std::string& address) {
  grpc::ChannelArguments arguments;
  arguments.SetInt(GRPC_ARG_USE_LOCAL_SUBCHANNEL_POOL, 1);
  arguments.SetInt(GRPC_ARG_INITIAL_RECONNECT_BACKOFF_MS, 100);
  arguments.SetInt(GRPC_ARG_MIN_RECONNECT_BACKOFF_MS, 100);
  arguments.SetInt(GRPC_ARG_MAX_RECONNECT_BACKOFF_MS, 200);
  return pb::SafetyMap::NewStub(
      grpc::CreateCustomChannel(address, grpc::InsecureChannelCredentials(), arguments));
}

// Two clients mix builds (each a new map), map reads, queries and listings over two replicas
// while B is stopped (SIGTERM) and started again on its port: B's failures are UNAVAILABLE
// (refused while draining, or no connection), A never fails, and every map a build
// acknowledged is stored with its checksum, the same on both replicas afterwards. A call that
// reaches B as its final Shutdown cancels what is left sees CANCELLED (the known race of
// drain_and_stop, also accepted by Lifecycle.GracefulShutdownWithCallsInFlight): counted apart,
// and only while B restarts.
TEST_F(ServerPostgres, MixedLoadWhileAReplicaRestartsLosesNothing) {
  ServerProcess a(dir_, uri_);
  auto b = std::make_unique<ServerProcess>(dir_, uri_);
  const std::string b_address = b->address();
  const BuildRun base = build(*a.stub(), "puma560", small_map(1000, 1));
  ASSERT_TRUE(base.status.ok()) << base.status.error_message();

  std::mutex mutex;
  std::vector<std::string> unexpected;
  std::map<std::int64_t, std::string> built;  // map id -> checksum, as acknowledged
  std::atomic<int> ok_on_a{0}, ok_on_b{0}, unavailable_on_b{0}, cancelled_on_b{0};
  std::atomic<bool> stop{false}, restarting{false};
  std::atomic<std::uint64_t> next_seed{100};
  const auto client = [&](int index) {
    auto on_a = quickly_reconnecting_stub(a.address());
    auto on_b = quickly_reconnecting_stub(b_address);
    for (int call = index; !stop; ++call) {
      const bool to_b = call % 2 == 1;
      pb::SafetyMap::Stub& stub = to_b ? *on_b : *on_a;
      grpc::Status status;
      std::string what;
      switch (call / 2 % 4) {
        case 0: {
          what = "BuildMap";
          const BuildRun run = build(stub, "puma560", small_map(600, next_seed++), 30);
          status = run.status;
          if (status.ok()) {
            std::lock_guard lock(mutex);
            built[run.result.map().map_id()] = run.result.map().checksum();
          }
          break;
        }
        case 1: {
          what = "GetMap";
          pb::GetMapRequest request;
          request.mutable_map()->set_map_id(base.result.map().map_id());
          request.add_cuboids(call % 5);
          pb::GetMapResponse response;
          status = stub.GetMap(context(10).get(), request, &response);
          break;
        }
        case 2: {
          what = "QueryPoint";
          pb::QueryPointRequest request;
          request.set_robot("puma560");
          const std::vector<double> q = {0.1 * (call % 7), -0.5, 0.4, 0.2, 0.3, 0.1};
          request.add_configurations()->mutable_joint_positions_rad()->Add(q.begin(), q.end());
          request.mutable_direction()->set_x(1);
          pb::QueryPointResponse response;
          status = stub.QueryPoint(context(10).get(), request, &response);
          break;
        }
        default: {
          what = "ListMaps";
          pb::ListMapsResponse response;
          status = stub.ListMaps(context(10).get(), {}, &response);
          break;
        }
      }
      if (status.ok()) {
        ++(to_b ? ok_on_b : ok_on_a);
      } else if (to_b && status.error_code() == grpc::StatusCode::UNAVAILABLE) {
        ++unavailable_on_b;
      } else if (to_b && restarting && status.error_code() == grpc::StatusCode::CANCELLED) {
        ++cancelled_on_b;
      } else {
        std::lock_guard lock(mutex);
        unexpected.push_back(what + (to_b ? " on B: " : " on A: ") +
                             std::to_string(status.error_code()) + " " + status.error_message());
      }
    }
  };
  std::thread first(client, 0), second(client, 1);
  EXPECT_TRUE(eventually([&] { return ok_on_a > 20 && ok_on_b > 20; }));
  restarting = true;
  EXPECT_EQ(b->stop(SIGTERM), 0);
  b = std::make_unique<ServerProcess>(dir_, uri_, std::vector<std::string>{"--listen", b_address});
  restarting = false;
  const int b_before = ok_on_b;
  EXPECT_TRUE(eventually([&] { return ok_on_b > b_before + 20; })) << b->log();
  stop = true;
  first.join();
  second.join();
  EXPECT_THAT(unexpected, ::testing::IsEmpty());

  // Every acknowledged map is there, with its checksum, on both replicas.
  auto on_a = a.stub();
  auto on_b = b->stub();
  EXPECT_GT(built.size(), 2u);
  for (const auto& [map_id, checksum] : built) {
    for (pb::SafetyMap::Stub* stub : {on_a.get(), on_b.get()}) {
      pb::GetMapRequest request;
      request.mutable_map()->set_map_id(map_id);
      request.add_cuboids(0);
      pb::GetMapResponse response;
      ASSERT_TRUE(stub->GetMap(context().get(), request, &response).ok()) << map_id;
      EXPECT_EQ(response.map().checksum(), checksum) << map_id;
    }
  }
  EXPECT_GE(postgres_.query_int(database_, "SELECT count(*) FROM maps"),
            static_cast<std::int64_t>(built.size()) + 1);
  std::printf(
      "calls answered: A %d, B %d; B while restarting: %d unavailable, %d cancelled; maps built "
      "%zu\n",
      ok_on_a.load(), ok_on_b.load(), unavailable_on_b.load(), cancelled_on_b.load(), built.size());
}

// Behind a pooler that cannot keep prepared statements, --db-prepared-statements 0 sends every
// statement unprepared: the replica registers, reads and restarts as with the cache. (That
// nothing is prepared then is checked on the connection itself, in
// StoragePostgres.TheStatementCacheKeepsToItsCap.) A negative count names the setting.
TEST_F(ServerPostgres, PreparedStatementsCanBeTurnedOffForAPooler) {
  std::int64_t robot_id = 0;
  for (int run = 0; run < 2; ++run) {
    ServerProcess server(dir_, uri_, {"--no-shipped-robots", "--db-prepared-statements", "0"});
    auto stub = server.stub();
    if (run == 0) {
      pb::RegisterRobotResponse registered;
      ASSERT_TRUE(register_planar(*stub, "planar_unprepared", &registered).ok());
      robot_id = registered.robot().id();
    }
    pb::GetRobotRequest request;
    request.set_robot("planar_unprepared");
    pb::GetRobotResponse response;
    ASSERT_TRUE(stub->GetRobot(context().get(), request, &response).ok());
    EXPECT_EQ(response.robot().id(), robot_id);
  }
  ServerProcess refused(dir_, uri_, {"--db-prepared-statements", "-1"}, WaitFor::kNothing);
  EXPECT_EQ(refused.wait(20.0), 2);  // a configuration error
  EXPECT_THAT(refused.log(),
              HasSubstr("db-prepared-statements: '-1' is out of range; it must be an integer "
                        "from 0 to 100000"));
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
