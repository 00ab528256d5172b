// The engine over a real SQLite file: robots, build-or-fetch maps, reopening, payload on a map,
// deletion, and a process killed in the middle of storing a map.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <sys/wait.h>
#include <unistd.h>
#include <algorithm>
#include <csignal>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>

#include "core/common/error.hpp"
#include "core/safety_map/codec.hpp"
#include "engine/service.hpp"
#include "storage/sqlite/database.hpp"
#include "storage/sqlite/sqlite_store.hpp"
#include "util/sha256.hpp"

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

// The figures a view reads, bit for bit those of the whole map: of every cuboid and direction
// the values of these columns, or every figure (`columns` empty: a map read whole).
void expect_figures(const MapHandle& figures, const SafetyMap& whole,
                    const std::vector<FigureColumnId>& columns) {
  const SafetyMap& map = *figures.map;
  EXPECT_TRUE(figures.figures_only);
  EXPECT_EQ(map.size(), 0);
  ASSERT_EQ(map.cuboids.size(), whole.cuboids.size());
  for (std::size_t c = 0; c < whole.cuboids.size(); ++c) {
    EXPECT_TRUE(map.cuboids[c].bounds.isApprox(whole.cuboids[c].bounds, 0.0));
    EXPECT_EQ(map.cuboids[c].index, whole.cuboids[c].index);
    EXPECT_TRUE(map.cuboids[c].samples.empty());
  }
  if (columns.empty()) {
    EXPECT_EQ(figures.figure_columns, nullptr);
    EXPECT_EQ(encode_figures(map), encode_figures(whole));
    return;
  }
  ASSERT_NE(figures.figure_columns, nullptr);
  EXPECT_TRUE(map.summaries.empty());
  const std::size_t D = static_cast<std::size_t>(whole.num_directions());
  for (const FigureColumnId& column : columns) {
    const auto it = figures.figure_columns->find(figure_column_name(column));
    ASSERT_NE(it, figures.figure_columns->end()) << figure_column_name(column);
    const std::vector<double>& values = *it->second;
    ASSERT_EQ(values.size(), whole.cuboids.size());
    for (std::size_t c = 0; c < whole.cuboids.size(); ++c) {
      const std::size_t at = c * D + static_cast<std::size_t>(column.direction);
      const double want = figure_value(whole.summaries[at], column.figure, column.statistic);
      EXPECT_EQ(std::memcmp(&values[c], &want, sizeof want), 0)
          << figure_column_name(column) << " " << c;
    }
  }
}

// get_map_figures: a view reads the map's cuboids and its own columns, never the samples; later
// views add their columns to the cached figures. A map stored before schema version 6 is read
// once from its version-5 row (read whole) or, older, from its samples, and its columns are then
// added to the store, where a fresh service finds them; a read-only store keeps none (here the
// whole map leaves a one-byte cache at once, the figures stay until the next map comes).
TEST(Service, AViewReadsItsColumnsAndOlderMapsGainTheirsOnce) {
  const std::string path = temp_db("service_figures");
  std::int64_t columns = 0, version5 = 0, without = 0, read_only_without = 0;
  std::map<std::int64_t, std::shared_ptr<const SafetyMap>> whole;
  {
    storage::SqliteStore store(path);
    Service service(store);
    service.register_shipped_robots();
    const std::int64_t robot_id = service.robot("puma560").record.id;
    columns = service.build_map(robot_id, small_params(1500)).record.id;
    version5 = service.build_map(robot_id, small_params(1600)).record.id;
    without = service.build_map(robot_id, small_params(1700)).record.id;
    read_only_without = service.build_map(robot_id, small_params(1800)).record.id;
    for (const std::int64_t id : {columns, version5, without, read_only_without})
      whole[id] = service.get_map(id).map;
  }
  {
    // As version-5 code stores a map (one row of figures) and as older code does (none).
    storage::Database raw(path, SQLITE_OPEN_READWRITE);
    raw.execute("DELETE FROM map_figure_columns WHERE map_id <> " + std::to_string(columns),
                "test");
    const std::string figures = encode_figures(*whole[version5]);
    storage::Statement insert(raw, "INSERT INTO map_figures(map_id, sha256, data) VALUES(?, ?, ?)",
                              "test");
    insert.bind(1, version5).bind(2, sha256_hex(figures));
    insert.bind_blob(3, figures).run();
  }
  storage::SqliteStore store(path);
  ServiceLimits limits;
  limits.map_cache_bytes = 1;
  Service service(store, limits);
  MapViewRequest mass;  // reflected mass median, every direction
  mass.directions = {0};
  MapViewRequest free_p95;
  free_p95.figure = ViewFigure::kOmegaFree;
  free_p95.statistic = ViewStatistic::kP95;
  MapViewRequest safe_min;
  safe_min.figure = ViewFigure::kSafeVelocity;
  safe_min.statistic = ViewStatistic::kMin;
  safe_min.iso.regions = {"hand_fingers"};
  MapViewRequest safe_median = safe_min;
  safe_median.statistic = ViewStatistic::kMedian;
  const auto all_directions = [](MapFigure figure, MapStatistic statistic) {
    std::vector<FigureColumnId> out;
    for (int d = 0; d < 6; ++d) out.push_back({figure, statistic, d});
    return out;
  };

  const MapHandle first = service.get_map_figures(columns, mass);
  EXPECT_EQ(first.record.sample_count, 1500);
  expect_figures(first, *whole[columns], {{MapFigure::kReflectedMass, MapStatistic::kMedian, 0}});
  const MapHandle second = service.get_map_figures(columns, free_p95);
  expect_figures(second, *whole[columns],
                 all_directions(MapFigure::kOmegaFree, MapStatistic::kP95));
  expect_figures(second, *whole[columns], {{MapFigure::kReflectedMass, MapStatistic::kMedian, 0}});
  const MapHandle third = service.get_map_figures(columns, safe_min);  // the largest masses
  expect_figures(third, *whole[columns],
                 all_directions(MapFigure::kReflectedMass, MapStatistic::kMax));
  EXPECT_EQ(service.get_map_figures(columns, safe_min).figure_columns,
            third.figure_columns);  // cached
  EXPECT_EQ(service.cache_stats().map_figures_reads, 1u);
  EXPECT_EQ(service.cache_stats().map_samples_decoded, 0u);
  const MapHandle samples = service.get_map_figures(columns, safe_median);
  EXPECT_FALSE(samples.figures_only);
  EXPECT_EQ(samples.map->size(), 1500);
  EXPECT_EQ(service.cache_stats().map_samples_decoded, 1u);

  // Stored by version-5 code: its row read whole, no sample decoded, its columns added.
  const MapHandle from_row = service.get_map_figures(version5, mass);
  expect_figures(from_row, *whole[version5], {});
  EXPECT_EQ(service.cache_stats().map_figures_reads, 2u);
  EXPECT_EQ(service.cache_stats().map_samples_decoded, 1u);
  // Stored before version 5: decoded once, its figures kept apart from its samples.
  const MapHandle decoded = service.get_map_figures(without, free_p95);
  expect_figures(decoded, *whole[without], {});
  EXPECT_EQ(service.cache_stats().map_samples_decoded, 2u);
  EXPECT_EQ(service.get_map_figures(without, mass).map, decoded.map);
  EXPECT_EQ(service.cache_stats().map_samples_decoded, 2u);
  for (const std::int64_t id : {version5, without}) {
    std::vector<storage::FigureColumn> want;
    for (auto& [name, data] : encode_figure_columns(*whole[id])) want.push_back({name, data});
    std::sort(want.begin(), want.end(),
              [](const auto& a, const auto& b) { return a.name < b.name; });
    EXPECT_EQ(store.read_figure_columns(id, {}), want) << "map " << id;
  }
  EXPECT_EQ(store.read_figures(version5), encode_figures(*whole[version5]));  // kept

  // A fresh service reads the added columns.
  Service fresh(store);
  expect_figures(fresh.get_map_figures(without, mass), *whole[without],
                 {{MapFigure::kReflectedMass, MapStatistic::kMedian, 0}});
  EXPECT_EQ(fresh.cache_stats().map_samples_decoded, 0u);
  EXPECT_EQ(fresh.cache_stats().map_figures_reads, 1u);

  // A read-only store answers the view and keeps no columns.
  {
    storage::SqliteStoreOptions options;
    options.read_only = true;
    storage::SqliteStore reader(path, options);
    Service reading(reader);
    expect_figures(reading.get_map_figures(read_only_without, mass), *whole[read_only_without], {});
  }
  EXPECT_TRUE(store.read_figure_columns(read_only_without, {}).empty());

  // Cached whole and as figures alone, a map is one map to revalidate.
  Service roomy(store);
  roomy.get_map_figures(columns, mass);
  roomy.get_map(columns);
  EXPECT_EQ(roomy.cache_stats().entries, 2u);
  const CacheCheck check = roomy.revalidate_cache();
  EXPECT_EQ(check.maps_kept, 1u);
  EXPECT_EQ(check.maps_dropped, 0u);
  EXPECT_EQ(roomy.cache_stats().entries, 2u);

  // A corrupt column is reported as such when a view reads it; bad views are named.
  {
    storage::Database raw(path, SQLITE_OPEN_READWRITE);
    raw.execute(
        "UPDATE map_figure_columns SET data = X'00' WHERE name = 'omega_zero.min.2' AND "
        "map_id = " +
            std::to_string(columns),
        "test");
  }
  Service checking(store);
  EXPECT_NO_THROW(checking.get_map_figures(columns, mass));
  MapViewRequest zero_min;
  zero_min.figure = ViewFigure::kOmegaZero;
  zero_min.statistic = ViewStatistic::kMin;
  EXPECT_THROW(checking.get_map_figures(columns, zero_min), storage::StorageError);
  zero_min.directions = {7};
  EXPECT_THROW(checking.get_map_figures(columns, zero_min), InvalidInput);
  EXPECT_THROW(checking.get_map_figures(columns + 100, mass), NotFound);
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

// A robot stored again elsewhere (a further name, or this replica's own write coming back as a
// notification) is read anew, not forgotten: its names stay answerable from memory, and the
// record carries the further name. One deleted elsewhere is forgotten; one not cached is left
// alone.
TEST(Service, RefreshedRecordStaysCachedWithItsNewName) {
  const std::string path = temp_db("refresh");
  storage::SqliteStore store(path);
  Service service(store);
  service.register_shipped_robots();
  const std::int64_t puma = service.robot("puma560").record.id;
  {
    storage::SqliteStore other_store(path);  // another writer
    Service other(other_store);
    RobotSpec spec;
    spec.name = "puma_again";
    std::ifstream file(std::string(SAFETYMAP_SOURCE_DIR) + "/robots/puma560.urdf");
    spec.urdf.assign(std::istreambuf_iterator<char>(file), {});
    ASSERT_EQ(other.register_robot(spec).record.id, puma);  // one content, one robot
  }
  service.refresh_robot_record(puma);
  const std::uint64_t reads = service.cache_stats().robot_store_reads;
  const Robot again = service.robot("puma560");
  EXPECT_EQ(service.cache_stats().robot_store_reads, reads);  // from memory
  EXPECT_EQ(again.record.other_names, std::vector<std::string>{"puma_again"});
  ASSERT_TRUE(service.robot_cached("puma560"));

  const std::int64_t panda = service.robot("panda").record.id;
  {
    storage::SqliteStore other(path);
    ASSERT_TRUE(other.delete_robot(panda));
  }
  service.refresh_robot_record(panda);
  EXPECT_FALSE(service.robot_cached("panda"));
  EXPECT_THROW(service.robot("panda"), NotFound);
  service.refresh_robot_record(987654);  // never cached: nothing read, nothing thrown
  EXPECT_TRUE(service.robot_cached("puma560"));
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
