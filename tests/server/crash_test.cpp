// Crash safety of the real server: safetymapd is killed with SIGKILL during registration, map
// builds and deletion, (a) by its testing fault hook right after each database write in turn,
// and (b) after N ms for a range of N. After every kill the file passes integrity_check, every
// listed map is complete (its checksum, sample count and blob digests verify), every map
// stored before is intact, and running the same requests again gives the same state as a run
// that was never interrupted (builds are deterministic: same checksums).
#include <gmock/gmock.h>

#include <cstdlib>

#include "fault_support.hpp"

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

class Crash : public ::testing::Test {
 protected:
  // One base database and the uninterrupted run's result, shared by the tests of this suite.
  static void SetUpTestSuite() {
    base_dir_ = new TempDir;
    const std::string base = base_dir_->file("base.db");
    {
      ServerProcess server(*base_dir_, base);
      auto stub = server.stub();
      for (const MapSpec& m : kEarlierMaps) {
        ASSERT_TRUE(build(*stub, m.robot, small_map(m.samples, m.seed)).status.ok());
      }
      earlier_ = new std::map<std::string, ListedMap>(listed_maps(*stub));
      ASSERT_EQ(server.stop(), 0);
    }
    // The reference: the scenario run once without interruption, on a copy.
    const std::string copy = base_dir_->file("reference.db");
    std::filesystem::copy_file(base, copy);
    ServerProcess server(*base_dir_, copy);
    auto stub = server.stub();
    const auto begin = Clock::now();
    const grpc::Status status = run_scenario(*stub);
    scenario_ms_ = std::chrono::duration<double, std::milli>(Clock::now() - begin).count();
    ASSERT_TRUE(status.ok()) << status.error_message();
    std::printf("uninterrupted scenario: %.0f ms\n", scenario_ms_);
    reference_ = new std::map<std::string, ListedMap>(listed_maps(*stub));
    reference_robots_ = new std::map<std::int64_t, std::string>(listed_robots(*stub));
  }

  static void TearDownTestSuite() {
    delete earlier_;
    delete reference_;
    delete reference_robots_;
    delete base_dir_;
  }

  void SetUp() override {
    if (base_dir_ == nullptr || reference_ == nullptr) GTEST_SKIP() << "no base database";
  }

  // A fresh copy of the base database.
  std::string fresh_copy(const std::string& name) {
    const std::string path = dir_.file(name);
    std::filesystem::copy_file(base_dir_->file("base.db"), path);
    return path;
  }

  // Everything that must hold after a kill; `what` names the kill point in failures.
  void expect_recovered(const std::string& path, const std::string& what) {
    SCOPED_TRACE(what);
    EXPECT_EQ(integrity_check(path), "ok");
    ServerProcess server(dir_, path);
    auto stub = server.stub();
    const auto maps = listed_maps(*stub);
    const auto robots = listed_robots(*stub);
    for (const auto& [key, map] : maps) {
      // Complete: the same checksum and size as the uninterrupted build of the same request.
      const auto* expected = reference_->contains(key) ? reference_ : earlier_;
      ASSERT_TRUE(expected->contains(key)) << "unexpected map " << key;
      EXPECT_EQ(map.checksum, expected->at(key).checksum) << key;
      EXPECT_EQ(map.sample_count, expected->at(key).sample_count) << key;
    }
    EXPECT_EQ(verify_maps(path, maps), "");
    EXPECT_EQ(read_maps(*stub, maps), "");
    // Earlier maps are intact, panda's only while panda itself exists (deleted together).
    bool panda = false;
    for (const auto& [id, name] : robots) panda = panda || name == "panda";
    for (const auto& [key, map] : *earlier_) {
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
    for (const auto& [key, map] : *reference_) want[key] = map.checksum;
    EXPECT_EQ(got, want);
    std::set<std::string> got_robots, want_robots;
    for (const auto& [id, name] : listed_robots(*stub)) got_robots.insert(name);
    for (const auto& [id, name] : *reference_robots_) want_robots.insert(name);
    EXPECT_EQ(got_robots, want_robots);
    EXPECT_EQ(server.stop(), 0);
    EXPECT_EQ(integrity_check(path), "ok");
  }

  static TempDir* base_dir_;
  static std::map<std::string, ListedMap>* earlier_;
  static std::map<std::string, ListedMap>* reference_;
  static std::map<std::int64_t, std::string>* reference_robots_;
  static double scenario_ms_;
  TempDir dir_;
};

TempDir* Crash::base_dir_ = nullptr;
std::map<std::string, ListedMap>* Crash::earlier_ = nullptr;
std::map<std::string, ListedMap>* Crash::reference_ = nullptr;
std::map<std::int64_t, std::string>* Crash::reference_robots_ = nullptr;
double Crash::scenario_ms_ = 0;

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

TEST_F(Crash, KilledAfterEachDatabaseWriteRecoversCompletely) {
  for (int k = 1; k <= kScenarioWrites; ++k) {
    const std::string path = fresh_copy("kill_after_" + std::to_string(k) + ".db");
    {
      std::unique_ptr<ServerProcess> server;
      {
        ScopedEnv env(kKillVariable, std::to_string(k));
        server = std::make_unique<ServerProcess>(
            dir_, path, std::vector<std::string>{"--testing-fault-injection"});
      }
      auto stub = server->stub();
      EXPECT_FALSE(run_scenario(*stub).ok()) << "k = " << k << ": the scenario has fewer writes";
      EXPECT_EQ(server->wait(20.0), 128 + SIGKILL) << "k = " << k;
      EXPECT_THAT(server->log(),
                  ::testing::HasSubstr("testing_fault_kill write=" + std::to_string(k)));
    }
    expect_recovered(path, "killed after write " + std::to_string(k));
  }
  // One write more than the scenario has: it completes, so every write above was a kill point.
  ScopedEnv env(kKillVariable, std::to_string(kScenarioWrites + 1));
  ServerProcess server(dir_, fresh_copy("no_kill.db"), {"--testing-fault-injection"});
  auto stub = server.stub();
  EXPECT_TRUE(run_scenario(*stub).ok());
  EXPECT_EQ(server.stop(), 0);
}

TEST_F(Crash, KilledAfterNMillisecondsRecoversCompletely) {
  // Kill points spread over the uninterrupted scenario's duration (from the suite's setup).
  constexpr int kPoints = 6;
  for (int i = 0; i < kPoints; ++i) {
    const auto delay = std::chrono::microseconds(
        static_cast<std::int64_t>(1000 * scenario_ms_ * (i + 0.5) / kPoints));
    const std::string path = fresh_copy("kill_at_" + std::to_string(i) + ".db");
    {
      ServerProcess server(dir_, path);
      auto stub = server.stub();
      std::thread killer([&] {
        std::this_thread::sleep_for(delay);
        server.signal(SIGKILL);
      });
      run_scenario(*stub);  // fails from the kill on
      killer.join();
      EXPECT_EQ(server.wait(20.0), 128 + SIGKILL);
    }
    expect_recovered(path, "killed after " + std::to_string(delay.count() / 1000) + " ms");
  }
}

// The hook needs both the testing flag and the variable: the variable alone does nothing.
TEST_F(Crash, FaultInjectionNeedsTheTestingFlag) {
  const std::string path = fresh_copy("no_flag.db");
  std::unique_ptr<ServerProcess> server;
  {
    ScopedEnv env(kKillVariable, "1");
    server = std::make_unique<ServerProcess>(dir_, path);
  }
  auto stub = server->stub();
  EXPECT_TRUE(run_scenario(*stub).ok());
  EXPECT_TRUE(server->running());
  EXPECT_EQ(server->stop(), 0);
  EXPECT_THAT(server->log(), ::testing::Not(::testing::HasSubstr("testing_fault")));
}

TEST_F(Crash, BadFaultInjectionValueRefusesToStart) {
  const std::string path = fresh_copy("bad_value.db");
  std::unique_ptr<ServerProcess> server;
  {
    ScopedEnv env(kKillVariable, "0");
    server = std::make_unique<ServerProcess>(
        dir_, path, std::vector<std::string>{"--testing-fault-injection"}, WaitFor::kNothing);
    EXPECT_EQ(server->wait(30.0), 1);
  }
  EXPECT_THAT(
      server->log(),
      ::testing::HasSubstr("SAFETYMAPD_TESTING_KILL_AFTER_WRITES: '0' must be an integer >= 1"));
}

}  // namespace
}  // namespace safetymap::testing
