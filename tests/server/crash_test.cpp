// Crash safety of the real server: safetymapd is killed with SIGKILL during registration, map
// builds and deletion, (a) by its testing fault hook right after each database write in turn,
// and (b) after N ms for a range of N. After every kill the file passes integrity_check, every
// listed map is complete (its checksum, sample count and blob digests verify), every map
// stored before is intact, and running the same requests again gives the same state as a run
// that was never interrupted (builds are deterministic: same checksums). On SQLite and (a
// representative subset of the kill points) on PostgreSQL.
#include <gmock/gmock.h>

#include <cstdlib>

#include "fault_support.hpp"
#include "tests/storage/backends.hpp"

namespace safetymap::testing {
namespace {

// Maps stored before the crash runs (robot, samples, seed), and the requests that are killed.
struct MapSpec {
  std::string robot;
  std::int64_t samples;
  std::uint64_t seed;
};
const std::vector<MapSpec> kEarlierMaps = {{"puma560", 800, 1}, {"panda", 600, 2}};

// 10 database writes: a robot row; map row, params blob and one sample block; map row, params
// blob and two sample blocks (more than 4096 samples); the deletion of panda with its map; a
// second robot row.
enum class Step { kRegister, kBuildSmall, kBuildTwoBlocks, kDelete, kRegisterSecond };
constexpr Step kScenario[] = {Step::kRegister, Step::kBuildSmall, Step::kBuildTwoBlocks,
                              Step::kDelete, Step::kRegisterSecond};
constexpr int kScenarioWrites = 10;

// Runs the scenario until a call fails; returns the failed call's status (OK: all done).
// A repeated run is idempotent: registering the same content and building a stored map answer
// from the store, and deleting a robot that is gone already is NOT_FOUND (accepted).
grpc::Status run_scenario(pb::SafetyMap::Stub& stub) {
  for (const Step step : kScenario) {
    grpc::Status status;
    switch (step) {
      case Step::kRegister:
        status = register_robot(stub, "planar", planar_urdf(0));
        break;
      case Step::kBuildSmall:
        status = build(stub, "planar", small_map(2000, 3)).status;
        break;
      case Step::kBuildTwoBlocks:
        status = build(stub, "planar", small_map(4500, 4)).status;
        break;
      case Step::kDelete:
        status = delete_robot(stub, "panda");
        if (status.error_code() == grpc::StatusCode::NOT_FOUND) status = grpc::Status::OK;
        break;
      case Step::kRegisterSecond:
        status = register_robot(stub, "planar2", planar_urdf(1));
        break;
    }
    if (!status.ok()) return status;
  }
  return grpc::Status::OK;
}

using storage::test::BackendDatabase;
using storage::test::BackendKind;

// One base database per backend (its earlier maps) and the uninterrupted run's result, made on
// first use and shared by the suite's tests on that backend.
struct CrashBase {
  std::unique_ptr<BackendDatabase> base;
  std::unique_ptr<BackendDatabase> reference_db;
  std::map<std::string, ListedMap> earlier, reference;
  std::map<std::int64_t, std::string> reference_robots;
  double scenario_ms = 0;
  bool ready = false;
};

class Crash : public ::testing::TestWithParam<BackendKind> {
 protected:
  static void SetUpTestSuite() { bases_ = new std::map<BackendKind, CrashBase>; }
  static void TearDownTestSuite() {
    delete bases_;
    bases_ = nullptr;
  }

  void SetUp() override {
    auto [it, fresh] = bases_->try_emplace(GetParam());
    base_ = &it->second;
    if (fresh) make_base(*base_);
    if (!base_->ready) GTEST_SKIP() << "no base database";
  }

  void make_base(CrashBase& made) {
    made.base = storage::test::make_database(GetParam());
    {
      ServerProcess server(dir_, made.base->spec());
      auto stub = server.stub();
      for (const MapSpec& m : kEarlierMaps) {
        ASSERT_TRUE(build(*stub, m.robot, small_map(m.samples, m.seed)).status.ok());
      }
      made.earlier = listed_maps(*stub);
      ASSERT_EQ(server.stop(), 0);
    }
    // The reference: the scenario run once without interruption, on a copy.
    made.reference_db = made.base->copy();
    ServerProcess server(dir_, made.reference_db->spec());
    auto stub = server.stub();
    const auto begin = Clock::now();
    const grpc::Status status = run_scenario(*stub);
    made.scenario_ms = std::chrono::duration<double, std::milli>(Clock::now() - begin).count();
    ASSERT_TRUE(status.ok()) << status.error_message();
    std::printf("uninterrupted scenario: %.0f ms\n", made.scenario_ms);
    made.reference = listed_maps(*stub);
    made.reference_robots = listed_robots(*stub);
    made.ready = true;
  }

  // A fresh copy of the base database.
  std::unique_ptr<BackendDatabase> fresh_copy() const { return base_->base->copy(); }

  // SQLite's own check of the file; PostgreSQL has no such check of a database.
  static void expect_integrity(const BackendDatabase& db) {
    if (db.kind() == BackendKind::kSqlite) {
      EXPECT_EQ(integrity_check(db.spec()), "ok");
    }
  }

  // Everything that must hold after a kill; `what` names the kill point in failures.
  void expect_recovered(const BackendDatabase& db, const std::string& what) {
    SCOPED_TRACE(what);
    expect_integrity(db);
    ServerProcess server(dir_, db.spec());
    auto stub = server.stub();
    const auto maps = listed_maps(*stub);
    const auto robots = listed_robots(*stub);
    for (const auto& [key, map] : maps) {
      // Complete: the same checksum and size as the uninterrupted build of the same request.
      const auto* expected = base_->reference.contains(key) ? &base_->reference : &base_->earlier;
      ASSERT_TRUE(expected->contains(key)) << "unexpected map " << key;
      EXPECT_EQ(map.checksum, expected->at(key).checksum) << key;
      EXPECT_EQ(map.sample_count, expected->at(key).sample_count) << key;
    }
    EXPECT_EQ(verify_maps(db.spec(), maps), "");
    EXPECT_EQ(read_maps(*stub, maps), "");
    // Earlier maps are intact, panda's only while panda itself exists (deleted together).
    bool panda = false;
    for (const auto& [id, name] : robots) panda = panda || name == "panda";
    for (const auto& [key, map] : base_->earlier) {
      if (key.starts_with("panda/") && !panda) {
        EXPECT_FALSE(maps.contains(key)) << key;
        continue;
      }
      ASSERT_TRUE(maps.contains(key)) << "lost " << key;
      EXPECT_EQ(maps.at(key).map_id, map.map_id) << key;
      EXPECT_EQ(maps.at(key).checksum, map.checksum) << key;
    }
    // Running the requests again completes them, with the uninterrupted run's result.
    const grpc::Status again = run_scenario(*stub);
    ASSERT_TRUE(again.ok()) << again.error_message();
    const auto after = listed_maps(*stub);
    std::map<std::string, std::string> got, want;
    for (const auto& [key, map] : after) got[key] = map.checksum;
    for (const auto& [key, map] : base_->reference) want[key] = map.checksum;
    EXPECT_EQ(got, want);
    std::set<std::string> got_robots, want_robots;
    for (const auto& [id, name] : listed_robots(*stub)) got_robots.insert(name);
    for (const auto& [id, name] : base_->reference_robots) want_robots.insert(name);
    EXPECT_EQ(got_robots, want_robots);
    EXPECT_EQ(server.stop(), 0);
    expect_integrity(db);
  }

  static std::map<BackendKind, CrashBase>* bases_;
  CrashBase* base_ = nullptr;
  TempDir dir_;
};

std::map<BackendKind, CrashBase>* Crash::bases_ = nullptr;
SAFETYMAP_ON_EVERY_BACKEND(Crash);

// The fault hook's own rules (not the database's): on SQLite only, on a new database.
class CrashHook : public Crash {
 protected:
  void SetUp() override {}
  std::unique_ptr<BackendDatabase> db_ = storage::test::make_database(GetParam());
};
INSTANTIATE_TEST_SUITE_P(Backends, CrashHook, ::testing::Values(BackendKind::kSqlite),
                         storage::test::backend_name);

// Sets an environment variable for the servers started while it lives.
class ScopedEnv {
 public:
  ScopedEnv(const char* name, const std::string& value) : name_(name) {
    setenv(name, value.c_str(), 1);
  }
  ~ScopedEnv() { unsetenv(name_); }
  ScopedEnv(const ScopedEnv&) = delete;
  ScopedEnv& operator=(const ScopedEnv&) = delete;

 private:
  const char* name_;
};

constexpr const char* kKillVariable = "SAFETYMAPD_TESTING_KILL_AFTER_WRITES";

// Every write on SQLite; on PostgreSQL (which rolls back what a lost connection left open) a
// representative subset: inside a map (after its parameter blob), after the last blob of the
// two-block map (before its commit), and inside the delete.
std::vector<int> kill_points(BackendKind kind) {
  if (kind == BackendKind::kPostgres) return {3, 8, 9};
  std::vector<int> all;
  for (int k = 1; k <= kScenarioWrites; ++k) all.push_back(k);
  return all;
}

TEST_P(Crash, KilledAfterEachDatabaseWriteRecoversCompletely) {
  for (const int k : kill_points(GetParam())) {
    const std::unique_ptr<BackendDatabase> db = fresh_copy();
    {
      std::unique_ptr<ServerProcess> server;
      {
        ScopedEnv env(kKillVariable, std::to_string(k));
        server = std::make_unique<ServerProcess>(
            dir_, db->spec(), std::vector<std::string>{"--testing-fault-injection"});
      }
      auto stub = server->stub();
      EXPECT_FALSE(run_scenario(*stub).ok()) << "k = " << k << ": the scenario has fewer writes";
      EXPECT_EQ(server->wait(20.0), 128 + SIGKILL) << "k = " << k;
      EXPECT_THAT(server->log(),
                  ::testing::HasSubstr("testing_fault_kill write=" + std::to_string(k)));
    }
    expect_recovered(*db, "killed after write " + std::to_string(k));
  }
  // One write more than the scenario has: it completes, so every write above was a kill point
  // (the hook counts the same writes on both backends).
  if (GetParam() != BackendKind::kSqlite) return;
  ScopedEnv env(kKillVariable, std::to_string(kScenarioWrites + 1));
  const std::unique_ptr<BackendDatabase> db = fresh_copy();
  ServerProcess server(dir_, db->spec(), {"--testing-fault-injection"});
  auto stub = server.stub();
  EXPECT_TRUE(run_scenario(*stub).ok());
  EXPECT_EQ(server.stop(), 0);
}

TEST_P(Crash, KilledAfterNMillisecondsRecoversCompletely) {
  // Kill points spread over the uninterrupted scenario's duration (from the suite's setup): 6 on
  // SQLite, 1 (halfway) on PostgreSQL.
  const int points = GetParam() == BackendKind::kPostgres ? 1 : 6;
  for (int i = 0; i < points; ++i) {
    const auto delay = std::chrono::microseconds(
        static_cast<std::int64_t>(1000 * base_->scenario_ms * (i + 0.5) / points));
    const std::unique_ptr<BackendDatabase> db = fresh_copy();
    {
      ServerProcess server(dir_, db->spec());
      auto stub = server.stub();
      std::thread killer([&] {
        std::this_thread::sleep_for(delay);
        server.signal(SIGKILL);
      });
      run_scenario(*stub);  // fails from the kill on
      killer.join();
      EXPECT_EQ(server.wait(20.0), 128 + SIGKILL);
    }
    expect_recovered(*db, "killed after " + std::to_string(delay.count() / 1000) + " ms");
  }
}

// The hook needs both the testing flag and the variable: the variable alone does nothing.
TEST_P(CrashHook, FaultInjectionNeedsTheTestingFlag) {
  const std::unique_ptr<BackendDatabase>& db = db_;
  std::unique_ptr<ServerProcess> server;
  {
    ScopedEnv env(kKillVariable, "1");
    server = std::make_unique<ServerProcess>(dir_, db->spec());
  }
  auto stub = server->stub();
  EXPECT_TRUE(run_scenario(*stub).ok());
  EXPECT_TRUE(server->running());
  EXPECT_EQ(server->stop(), 0);
  EXPECT_THAT(server->log(), ::testing::Not(::testing::HasSubstr("testing_fault")));
}

TEST_P(CrashHook, BadFaultInjectionValueRefusesToStart) {
  const std::unique_ptr<BackendDatabase>& db = db_;
  std::unique_ptr<ServerProcess> server;
  {
    ScopedEnv env(kKillVariable, "0");
    server = std::make_unique<ServerProcess>(
        dir_, db->spec(), std::vector<std::string>{"--testing-fault-injection"}, WaitFor::kNothing);
    EXPECT_EQ(server->wait(30.0), 1);
  }
  EXPECT_THAT(
      server->log(),
      ::testing::HasSubstr("SAFETYMAPD_TESTING_KILL_AFTER_WRITES: '0' must be an integer >= 1"));
}

// The shipped safetymapd has no fault injection: the flag is unknown to it, and the hook's
// variable is not even in the binary (only safetymapd-testing, built with the tests, has both).
TEST(ShippedDaemon, HasNoFaultInjection) {
  TempDir dir;
  const CliRun started =
      run_cli("--db " + dir.file("shipped.db") + " --listen 127.0.0.1:0 " + kFaultInjectionFlag,
              kServerBinary);
  EXPECT_EQ(started.status, 2);
  EXPECT_THAT(started.err, ::testing::HasSubstr("unknown setting 'testing-fault-injection'"));
  std::ifstream binary(kServerBinary, std::ios::binary);
  const std::string bytes((std::istreambuf_iterator<char>(binary)),
                          std::istreambuf_iterator<char>());
  ASSERT_GT(bytes.size(), 1000u);
  EXPECT_EQ(bytes.find(kKillVariable), std::string::npos);
  EXPECT_EQ(bytes.find("testing_fault_kill"), std::string::npos);
}

}  // namespace
}  // namespace safetymap::testing
