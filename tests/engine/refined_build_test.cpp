// Map builds with refinement: identity, phases, storage with the map, reload, determinism
// across thread counts, cancellation and a failed store leaving nothing behind.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <unistd.h>
#include <filesystem>

#include "core/common/error.hpp"
#include "engine/service.hpp"
#include "storage/sqlite/database.hpp"
#include "storage/sqlite/sqlite_store.hpp"

namespace safetymap::engine {
namespace {

using ::testing::HasSubstr;

std::string temp_db(const std::string& name) {
  const std::string path = ::testing::TempDir() + name + std::to_string(getpid()) + ".db";
  for (const char* suffix : {"", "-wal", "-shm"}) std::filesystem::remove(path + suffix);
  return path;
}

MapParams small_params() {
  MapParams p;
  p.samples = 1200;
  p.seed = 11;
  p.directions = {Vec3::UnitX(), Vec3::UnitZ()};
  return p;
}

BuildRefinement refine_cuboids(std::vector<int> cuboids, int starts = 2) {
  BuildRefinement r;
  r.enabled = true;
  r.cuboids = std::move(cuboids);
  r.starts = starts;
  return r;
}

std::int64_t count_rows(const std::string& path, const std::string& table) {
  storage::Database db(path, SQLITE_OPEN_READONLY);
  return std::stoll(db.query_text("SELECT count(*) FROM " + table, "count"));
}

void expect_same(const MapRefinement& a, const MapRefinement& b) {
  ASSERT_EQ(a.cells.size(), b.cells.size());
  for (std::size_t i = 0; i < a.cells.size(); ++i) {
    const CuboidRefinement &x = a.cells[i], &y = b.cells[i];
    EXPECT_EQ(x.cuboid, y.cuboid);
    EXPECT_EQ(x.direction, y.direction);
    for (auto member : {&CuboidRefinement::mass_max, &CuboidRefinement::mass_min,
                        &CuboidRefinement::omega_zero_max, &CuboidRefinement::omega_free_max}) {
      const RefinedExtreme &ex = x.*member, &ey = y.*member;
      EXPECT_EQ(ex.refined, ey.refined);
      EXPECT_EQ(ex.sampled, ey.sampled);
      EXPECT_EQ(ex.sampled_sample, ey.sampled_sample);
      EXPECT_EQ(ex.q, ey.q);
      EXPECT_EQ(ex.p_WR, ey.p_WR);
      EXPECT_EQ(ex.improved, ey.improved);
    }
  }
}

TEST(RefinedBuild, IsItsOwnMapStoredWithItsExtremesAndReloadedBitExact) {
  const std::string path = temp_db("refined_build");
  const BuildRefinement refine = refine_cuboids({4, 1});
  MapHandle plain, refined;
  {
    storage::SqliteStore store(path);
    Service service(store);
    service.register_shipped_robots();
    const std::int64_t puma = service.robot("puma560").record.id;
    plain = service.build_map(puma, small_params());
    EXPECT_FALSE(plain.refinement);
    std::vector<std::pair<BuildPhase, double>> seen;
    BuildControl control;
    control.progress = [&](BuildPhase phase, double f) { seen.emplace_back(phase, f); };
    refined = service.build_map(puma, small_params(), control, refine);
    EXPECT_FALSE(refined.existed);
    EXPECT_NE(refined.record.id, plain.record.id);
    EXPECT_NE(refined.record.params_hash, plain.record.params_hash);
    EXPECT_EQ(refined.refine.cuboids, (std::vector<int>{1, 4}));  // sorted
    EXPECT_THAT(refined.record.params_json, HasSubstr(R"("refine":{"starts":2,"cuboids":[1,4]})"));

    // Sampling, then refining; each phase ends at 1.
    ASSERT_FALSE(seen.empty());
    EXPECT_EQ(seen.front().first, BuildPhase::kSampling);
    EXPECT_EQ(seen.back(), std::pair(BuildPhase::kRefining, 1.0));
    const auto first_refining = std::find_if(
        seen.begin(), seen.end(), [](const auto& p) { return p.first == BuildPhase::kRefining; });
    ASSERT_NE(first_refining, seen.begin());
    EXPECT_EQ(std::prev(first_refining)->second, 1.0);
    EXPECT_TRUE(std::all_of(first_refining, seen.end(),
                            [](const auto& p) { return p.first == BuildPhase::kRefining; }));

    // The same map (samples) underneath; two cuboids x two directions refined.
    EXPECT_EQ(refined.map->reflected_mass_kg, plain.map->reflected_mass_kg);
    ASSERT_TRUE(refined.refinement);
    ASSERT_EQ(refined.refinement->cells.size(), 4u);
    const int D = refined.map->num_directions();
    for (const CuboidRefinement& cell : refined.refinement->cells) {
      const DirectionSummary& s =
          refined.map->summaries[static_cast<std::size_t>(cell.cuboid * D + cell.direction)];
      EXPECT_GE(cell.mass_max.refined, s.reflected_mass_kg.max);  // never below the samples
      EXPECT_EQ(cell.mass_max.sampled, s.reflected_mass_kg.max);
      EXPECT_LE(cell.mass_min.refined, s.reflected_mass_kg.min);
      EXPECT_GE(cell.omega_free_max.refined, s.omega_free_mps.max);
      EXPECT_GE(cell.omega_zero_max.refined, s.omega_zero_mps.max);
      EXPECT_EQ(cell.mass_max.q.size(), 6);
    }
    EXPECT_EQ(count_rows(path, "map_refined_extremes"), 4 * 4);

    // Found again under the same refinement (cuboid order does not matter), not under another.
    EXPECT_EQ(service.find_map(puma, small_params(), refine_cuboids({1, 4}))->record.id,
              refined.record.id);
    EXPECT_EQ(service.find_map(puma, small_params())->record.id, plain.record.id);
    EXPECT_FALSE(service.find_map(puma, small_params(), refine_cuboids({1, 4}, 3)));
  }
  storage::SqliteStore store(path);
  Service service(store);
  const MapHandle again = service.get_map(refined.record.id);
  EXPECT_EQ(again.refine, refined.refine);
  ASSERT_TRUE(again.refinement);
  expect_same(*again.refinement, *refined.refinement);
  EXPECT_FALSE(service.get_map(plain.record.id).refinement);
}

TEST(RefinedBuild, SameResultWhateverTheThreadCount) {
  std::vector<MapRefinement> results;
  for (int threads : {1, 2, 3}) {
    storage::SqliteStore store(":memory:");
    Service service(store);
    service.register_shipped_robots();
    BuildControl control;
    control.threads = threads;
    results.push_back(*service
                           .build_map(service.robot("puma560").record.id, small_params(), control,
                                      refine_cuboids({0, 2, 5}))
                           .refinement);
  }
  expect_same(results[0], results[1]);
  expect_same(results[0], results[2]);
}

TEST(RefinedBuild, CancelledWhileRefiningStoresNothing) {
  const std::string path = temp_db("refine_cancel");
  storage::SqliteStore store(path);
  Service service(store);
  service.register_shipped_robots();
  std::atomic<bool> cancel{false};
  BuildControl control;
  control.cancel = &cancel;
  control.progress = [&](BuildPhase phase, double) {
    if (phase == BuildPhase::kRefining) cancel = true;
  };
  BuildRefinement all;
  all.enabled = true;
  EXPECT_THROW(service.build_map(service.robot("puma560").record.id, small_params(), control, all),
               Cancelled);
  EXPECT_TRUE(service.list_maps(std::nullopt).empty());
  EXPECT_EQ(count_rows(path, "map_refined_extremes"), 0);
}

TEST(RefinedBuild, AFailedStoreLeavesNeitherMapNorRefinedRows) {
  const std::string path = temp_db("refine_fail");
  storage::SqliteStoreOptions options;
  options.test_after_blob_insert = [](std::size_t blobs) {
    if (blobs == 2) throw std::runtime_error("disk gone");
  };
  {
    storage::SqliteStore store(path, options);
    Service service(store);
    service.register_shipped_robots();
    EXPECT_THROW(service.build_map(service.robot("puma560").record.id, small_params(), {},
                                   refine_cuboids({0})),
                 std::runtime_error);
  }
  EXPECT_EQ(count_rows(path, "maps"), 0);
  EXPECT_EQ(count_rows(path, "map_blobs"), 0);
  EXPECT_EQ(count_rows(path, "map_refined_extremes"), 0);
}

TEST(RefinedBuild, BadRefinementNamesTheField) {
  storage::SqliteStore store(":memory:");
  Service service(store);
  service.register_shipped_robots();
  const std::int64_t puma = service.robot("puma560").record.id;
  EXPECT_THAT([&] { service.build_map(puma, small_params(), {}, refine_cuboids({0}, 0)); },
              ::testing::ThrowsMessage<InvalidInput>("refine_starts = 0 must be 1 to 64"));
  EXPECT_THAT([&] { service.build_map(puma, small_params(), {}, refine_cuboids({-2})); },
              ::testing::ThrowsMessage<InvalidInput>("refine_cuboids[0] = -2 must be >= 0"));
  EXPECT_THAT([&] { service.build_map(puma, small_params(), {}, refine_cuboids({100000})); },
              ::testing::ThrowsMessage<InvalidInput>(
                  HasSubstr("refine_cuboids: cuboid 100000 does not exist")));
  EXPECT_TRUE(service.list_maps(std::nullopt).empty());
}

}  // namespace
}  // namespace safetymap::engine
