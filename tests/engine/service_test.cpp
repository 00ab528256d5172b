// The engine over a real SQLite file: robots, build-or-fetch maps, reopening, payload on a map,
// deletion, and a process killed in the middle of storing a map.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <sys/wait.h>
#include <unistd.h>
#include <csignal>
#include <cstring>
#include <filesystem>
#include <fstream>

#include "core/common/error.hpp"
#include "core/safety_map/codec.hpp"
#include "engine/service.hpp"
#include "storage/sqlite.hpp"
#include "storage/sqlite_store.hpp"

namespace safetymap::engine {
namespace {

using ::testing::HasSubstr;

std::string temp_db(const std::string& name) {
  const std::string path = ::testing::TempDir() + name + std::to_string(getpid()) + ".db";
  for (const char* suffix : {"", "-wal", "-shm"}) std::filesystem::remove(path + suffix);
  return path;
}

MapParams small_params(std::int64_t samples = 1500) {
  MapParams p;
  p.samples = samples;
  p.seed = 5;
  return p;
}

Payload paper_payload() {
  Payload p;
  p.mass_kg = 2.0;
  p.p_ECm = Vec3(0.05, 0.01, 0.015);
  p.I_Cm_E = Vec3(0.2, 0.3, 0.4).asDiagonal();
  p.points.push_back({"tool_tip", Vec3(0, 0, 0.1)});
  return p;
}

TEST(Service, RegistersShippedRobotsOnceAndFindsThemByNameOrId) {
  storage::SqliteStore store(":memory:");
  Service service(store);
  EXPECT_EQ(service.register_shipped_robots(),
            (std::vector<std::string>{"puma560", "panda", "ur5e"}));
  service.register_shipped_robots();  // same content: no duplicates
  ASSERT_EQ(service.list_robots().size(), 3u);
  const Robot puma = service.robot("puma560");
  EXPECT_EQ(puma.model->dof(), 6);
  EXPECT_EQ(service.robot(std::to_string(puma.record.id)).record.name, "puma560");
  EXPECT_EQ(service.robot("panda").model->dof(), 7);
  try {
    service.robot("kuka");
    FAIL();
  } catch (const NotFound& e) {
    EXPECT_STREQ(
        e.what(),
        "robot 'kuka' does not exist; no registered name is close to it (ListRobots lists all 3)");
  }
  try {
    service.robot("Panda ");
    FAIL();
  } catch (const NotFound& e) {
    EXPECT_STREQ(e.what(), "robot 'Panda ' does not exist; did you mean 'panda'?");
  }
  EXPECT_THROW(service.robot(std::int64_t{999}), NotFound);
}

TEST(Service, RegistrationValidatesAndKeepsOverrides) {
  storage::SqliteStore store(":memory:");
  Service service(store);
  RobotSpec spec;
  spec.name = "bad";
  spec.urdf = "<robot name='x'><link name='a'/></robot>";
  EXPECT_THROW(service.register_robot(spec), InvalidInput);
  EXPECT_TRUE(service.list_robots().empty());
  spec.name = "123";
  EXPECT_THAT([&] { service.register_robot(spec); },
              ::testing::ThrowsMessage<InvalidInput>(HasSubstr("is all digits")));

  std::ifstream file(std::string(SAFETYMAP_SOURCE_DIR) + "/robots/puma560.urdf");
  spec.urdf.assign(std::istreambuf_iterator<char>(file), {});
  spec.name = "geared_puma";
  spec.overrides["joint2"].armature = 2.3;
  spec.overrides["joint1"].velocity_limit = 1.0;
  const Robot r = service.register_robot(spec);
  EXPECT_EQ(r.record.overrides_json,
            "{\"joint1\":{\"velocity_limit\":1},\"joint2\":{\"armature\":2.2999999999999998}}");
  // A fresh service reloads the model from the stored record, overrides included.
  Service again(store);
  const Robot reloaded = again.robot("geared_puma");
  EXPECT_EQ(reloaded.model->dof_at(1).armature, 2.3);
  EXPECT_EQ(reloaded.model->dof_at(0).velocity_limit, 1.0);
  EXPECT_EQ(Service::parse_overrides_json(r.record.overrides_json).size(), 2u);
  EXPECT_THROW(Service::parse_overrides_json("{\"j\":{\"spin\":1}}"), InvalidInput);
}

// A map looked up by parameters that no stored map has: the message lists what the robot has.
TEST(Service, AMissingMapListsTheMapsTheRobotHas) {
  storage::SqliteStore store(temp_db("service_missing_map"));
  Service service(store);
  service.register_shipped_robots();
  const std::int64_t robot_id = service.robot("puma560").record.id;
  const auto message = [&](const MapParams& params) {
    try {
      service.require_map(robot_id, params);
    } catch (const NotApplicable& e) {
      return std::string(e.what());
    }
    return std::string("found");
  };
  EXPECT_EQ(message(small_params(100)),
            "robot 'puma560' has no map with these parameters yet; build it with BuildMap (it "
            "has no maps)");
  const std::int64_t first = service.build_map(robot_id, small_params(100)).record.id;
  EXPECT_EQ(service.require_map(robot_id, small_params(100)).record.id, first);
  MapParams other = small_params(101);
  other.cuboid_side_m = 0.5;
  other.directions.resize(2);
  const std::int64_t second = service.build_map(robot_id, other).record.id;
  EXPECT_EQ(message(small_params(102)),
            "robot 'puma560' has no map with these parameters yet; build it with BuildMap, or "
            "select one of its 2 maps by id (map_id; CLI: --map ID): map " +
                std::to_string(second) +
                " (101 samples, seed 5, cuboid side 0.5 m, 2 directions); map " +
                std::to_string(first) + " (100 samples, seed 5, cuboid side 0.25 m, 6 directions)");
  // Past kListedMaps, the rest are counted, not listed.
  for (int i = 0; i < static_cast<int>(Service::kListedMaps); ++i) {
    service.build_map(robot_id, small_params(110 + i));
  }
  const std::string many = message(small_params(102));
  EXPECT_THAT(many, ::testing::HasSubstr("select one of its 10 maps by id"));
  EXPECT_THAT(many, ::testing::EndsWith("; and 2 more (safetymap robots --robot NAME lists them)"));
  EXPECT_THAT(many, ::testing::Not(::testing::HasSubstr("(100 samples")));  // oldest not listed
}

TEST(Service, BuildsOnceThenServesTheStoredMapBitForBit) {
  const std::string path = temp_db("service_map");
  std::int64_t map_id = 0, robot_id = 0;
  std::vector<std::string> encoded;
  {
    storage::SqliteStore store(path);
    Service service(store);
    service.register_shipped_robots();
    robot_id = service.robot("puma560").record.id;
    const MapHandle built = service.build_map(robot_id, small_params());
    EXPECT_FALSE(built.existed);
    EXPECT_EQ(built.record.sample_count, 1500);
    map_id = built.record.id;
    encoded = encode_samples(*built.map);
    BuildControl control;
    int progress_calls = 0;
    control.progress = [&](BuildPhase, double) { ++progress_calls; };
    const MapHandle again = service.build_map(robot_id, small_params(), control);
    EXPECT_TRUE(again.existed);
    EXPECT_EQ(progress_calls, 0);  // nothing was built
    EXPECT_EQ(again.record.id, map_id);
    EXPECT_EQ(service.list_maps(robot_id).size(), 1u);
    ASSERT_TRUE(service.find_map(robot_id, small_params()).has_value());
    EXPECT_FALSE(service.find_map(robot_id, small_params(1501)).has_value());
  }
  // Reopened file: the same map, decoded from SQLite, equal to the built one.
  storage::SqliteStore store(path);
  Service service(store);
  const MapHandle loaded = service.get_map(map_id);
  EXPECT_EQ(encode_samples(*loaded.map), encoded);
  EXPECT_EQ(service.cache_stats().misses, 1u);
  service.get_map(map_id);
  EXPECT_EQ(service.cache_stats().hits, 1u);

  PayloadMapOptions options;
  options.iso.regions = {"chest"};
  const PayloadMapResult result = service.payload_on_map(map_id, paper_payload(), options);
  EXPECT_EQ(result.mass_matrix_evaluations, 0u);
  EXPECT_EQ(result.cells.size(), loaded.map->cuboids.size() * 6);

  service.delete_robot(robot_id);
  EXPECT_THROW(service.get_map(map_id), NotFound);
  EXPECT_TRUE(service.list_maps(std::nullopt).empty());
}

// get_map_figures: a map's stored figures without its samples; a map without stored figures
// (stored before schema version 5) decoded once, its figures kept apart from its samples (here the
// whole map leaves a one-byte cache at once, the figures stay until the next map comes).
TEST(Service, AMapsFiguresComeFromTheStoreOrOnceFromItsSamples) {
  const std::string path = temp_db("service_figures");
  std::int64_t with_figures = 0, without = 0;
  {
    storage::SqliteStore store(path);
    Service service(store);
    service.register_shipped_robots();
    const std::int64_t robot_id = service.robot("puma560").record.id;
    with_figures = service.build_map(robot_id, small_params(1500)).record.id;
    without = service.build_map(robot_id, small_params(1600)).record.id;
  }
  {
    storage::Database raw(path, SQLITE_OPEN_READWRITE);
    raw.execute("DELETE FROM map_figures WHERE map_id = " + std::to_string(without), "test");
  }
  storage::SqliteStore store(path);
  ServiceLimits limits;
  limits.map_cache_bytes = 1;
  Service service(store, limits);
  const auto same_figures = [](const SafetyMap& figures, const SafetyMap& whole) {
    EXPECT_EQ(figures.size(), 0);
    EXPECT_EQ(encode_figures(figures), encode_figures(whole));
    ASSERT_EQ(figures.cuboids.size(), whole.cuboids.size());
    for (std::size_t c = 0; c < whole.cuboids.size(); ++c) {
      EXPECT_TRUE(figures.cuboids[c].bounds.isApprox(whole.cuboids[c].bounds, 0.0));
      EXPECT_TRUE(figures.cuboids[c].samples.empty());
    }
  };

  const MapHandle first = service.get_map_figures(without);
  EXPECT_FALSE(first.figures_only);  // decoded for its figures
  EXPECT_EQ(service.cache_stats().map_samples_decoded, 1u);
  EXPECT_EQ(service.cache_stats().entries, 1u);  // the figures alone
  const MapHandle again = service.get_map_figures(without);
  EXPECT_TRUE(again.figures_only);
  EXPECT_EQ(service.cache_stats().map_samples_decoded, 1u);
  same_figures(*again.map, *first.map);

  const MapHandle stored = service.get_map_figures(with_figures);
  EXPECT_TRUE(stored.figures_only);
  EXPECT_EQ(stored.record.sample_count, 1500);
  EXPECT_EQ(service.cache_stats().map_samples_decoded, 1u);
  EXPECT_EQ(service.cache_stats().map_figures_reads, 1u);
  const MapHandle whole = service.with_samples(stored);
  EXPECT_FALSE(whole.figures_only);
  EXPECT_EQ(whole.map->size(), 1500);
  EXPECT_EQ(service.cache_stats().map_samples_decoded, 2u);
  same_figures(*stored.map, *whole.map);
  EXPECT_EQ(service.with_samples(whole).map, whole.map);  // a whole map is returned as it is

  // Cached whole and as figures alone, a map is one map to revalidate.
  Service roomy(store);
  roomy.get_map_figures(with_figures);
  roomy.get_map(with_figures);
  EXPECT_EQ(roomy.cache_stats().entries, 2u);
  const CacheCheck check = roomy.revalidate_cache();
  EXPECT_EQ(check.maps_kept, 1u);
  EXPECT_EQ(check.maps_dropped, 0u);
  EXPECT_EQ(roomy.cache_stats().entries, 2u);

  // Corrupt figures are reported as such.
  {
    storage::Database raw(path, SQLITE_OPEN_READWRITE);
    raw.execute(
        "UPDATE map_figures SET data = X'00' WHERE map_id = " + std::to_string(with_figures),
        "test");
  }
  storage::SqliteStore reopened(path);
  Service fresh(reopened);
  EXPECT_THROW(fresh.get_map_figures(with_figures), storage::StorageError);
  EXPECT_THROW(fresh.get_map_figures(with_figures + without), NotFound);
}

TEST(Service, CancelledBuildStoresNothing) {
  storage::SqliteStore store(":memory:");
  Service service(store);
  service.register_shipped_robots();
  std::atomic<bool> cancel{true};
  BuildControl control;
  control.cancel = &cancel;
  const std::int64_t id = service.robot("puma560").record.id;
  EXPECT_THROW(service.build_map(id, small_params(50000), control), Cancelled);
  EXPECT_TRUE(service.list_maps(id).empty());
}

// A process killed while it writes a map leaves no partial map; the build can run again.
TEST(Service, KilledWhileStoringLeavesNoPartialMap) {
  const std::string path = temp_db("service_crash");
  std::int64_t robot_id = 0;
  {
    storage::SqliteStore store(path);
    Service service(store);
    service.register_shipped_robots();
    robot_id = service.robot("puma560").record.id;
    service.build_map(robot_id, small_params(600));  // a complete map that must survive
  }
  for (int kill_after : {1, 2}) {
    const pid_t child = fork();
    if (child == 0) {
      storage::SqliteStoreOptions options;
      options.test_after_blob_insert = [kill_after](std::size_t n) {
        if (static_cast<int>(n) >= kill_after) raise(SIGKILL);
      };
      storage::SqliteStore store(path, options);
      Service service(store);
      service.build_map(robot_id, small_params(9000));  // 3 sample blocks + params
      _exit(0);
    }
    int status = 0;
    waitpid(child, &status, 0);
    ASSERT_TRUE(WIFSIGNALED(status)) << "kill_after " << kill_after;
    storage::SqliteStore store(path);  // runs integrity_check on open
    Service service(store);
    const auto maps = service.list_maps(robot_id);
    ASSERT_EQ(maps.size(), 1u);
    EXPECT_EQ(maps[0].sample_count, 600);
    store.verify_map(maps[0].id);
  }
  storage::SqliteStore store(path);
  Service service(store);
  EXPECT_EQ(service.build_map(robot_id, small_params(9000)).record.sample_count, 9000);
}

// After changes it did not see (another process on the same database), the cache keeps the
// robots and maps still stored and drops the others with their maps; a robot it keeps is then
// answered without a store read.
TEST(Service, RevalidatedCacheKeepsWhatIsStillStored) {
  const std::string path = temp_db("revalidate");
  storage::SqliteStore store(path);
  Service service(store);
  service.register_shipped_robots();
  const std::int64_t puma = service.robot("puma560").record.id;
  const std::int64_t panda = service.robot("panda").record.id;
  const std::int64_t map = service.build_map(panda, small_params(600)).record.id;
  EXPECT_TRUE(service.has_cached_answers());
  EXPECT_EQ(service.cache_stats().entries, 1u);
  {
    storage::SqliteStore other(path);  // another writer, unseen by the service
    ASSERT_TRUE(other.delete_robot(panda));
  }
  const CacheCheck check = service.revalidate_cache();
  EXPECT_EQ(check.robots_kept, 2u);  // puma560 and ur5e (its model, from the registration)
  EXPECT_EQ(check.robots_dropped, 1u);
  EXPECT_EQ(check.maps_kept, 0u);
  EXPECT_EQ(check.maps_dropped, 1u);
  EXPECT_EQ(service.cache_stats().entries, 0u);
  const std::uint64_t reads = service.cache_stats().robot_store_reads;
  EXPECT_EQ(service.robot("puma560").record.id, puma);
  EXPECT_EQ(service.cache_stats().robot_store_reads, reads);  // from memory
  EXPECT_THROW(service.robot("panda"), NotFound);
  EXPECT_THROW(service.get_map(map), NotFound);
  service.forget_robot(std::nullopt);
  EXPECT_FALSE(service.has_cached_answers());
}

}  // namespace
}  // namespace safetymap::engine
