// Maps: bit-exact round trips, deduplication, listing, deletion, validation and atomicity, on
// every backend.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <bit>
#include <cmath>
#include <limits>

#include "backends.hpp"
#include "storage/sqlite/sqlite_store.hpp"

namespace safetymap::storage {
namespace {

using test::blobs_of_kind;
using test::make_map;
using test::make_robot;
using test::random_bytes;
using ::testing::ElementsAre;
using ::testing::Field;
using ::testing::IsEmpty;

// Several megabytes of binary data with embedded NULs, plus edge cases: an empty blob and blobs
// handed over out of seq order.
NewMap big_map(std::int64_t robot_id) {
  NewMap map{robot_id, R"({"samples":3000,"seed":7})", "params-big", 3000, {}};
  map.blobs.push_back({"samples", 2, random_bytes(3 * 1024 * 1024 + 17, 2)});
  map.blobs.push_back({"samples", 0, random_bytes(3 * 1024 * 1024, 0)});
  map.blobs.push_back({"samples", 1, random_bytes(1, 1)});
  map.blobs.push_back({"summary", 0, std::string("\0summary\0", 9)});
  map.blobs.push_back({"empty", 0, ""});
  return map;
}

void expect_map_contents(const Store& store, const MapRecord& record, const NewMap& map) {
  for (const std::string kind : {"samples", "summary", "empty"}) {
    const std::vector<Blob> blobs = store.read_blobs(record.id, kind);
    ASSERT_EQ(blobs, blobs_of_kind(map, kind)) << "kind " << kind;  // bit-exact, seq order
  }
  EXPECT_NO_THROW(store.verify_map(record.id));
}

class StorageMaps : public test::BackendTest {};
SAFETYMAP_ON_EVERY_BACKEND(StorageMaps);

TEST_P(StorageMaps, RoundTripIsBitExact) {
  const auto opened = db_->open();
  Store& store = *opened;
  const RobotRecord robot = store.put_robot(make_robot("arm"));
  const NewMap map = big_map(robot.id);
  const MapRecord record = store.put_map(map);
  EXPECT_GT(record.id, 0);
  EXPECT_EQ(record.robot_id, robot.id);
  EXPECT_EQ(record.params_json, map.params_json);
  EXPECT_EQ(record.params_hash, "params-big");
  EXPECT_EQ(record.status, "complete");
  EXPECT_EQ(record.sample_count, 3000);
  EXPECT_GT(record.created_unix_ms, 0);
  EXPECT_EQ(record.checksum, map_checksum(map.blobs));
  EXPECT_EQ(store.get_map(record.id), record);
  EXPECT_EQ(store.find_map(robot.id, "params-big"), record);
  expect_map_contents(store, record, map);
  EXPECT_THAT(store.read_blobs(record.id, "no-such-kind"), IsEmpty());
}

TEST_P(StorageMaps, ReopenedStoreGivesTheSameData) {
  RobotRecord robot;
  MapRecord record;
  const NewMap map = big_map(1);
  {
    const auto store = db_->open();
    robot = store->put_robot(make_robot("arm"));
    ASSERT_EQ(robot.id, 1);
    record = store->put_map(map);
  }
  const auto store = db_->open();
  EXPECT_THAT(store->list_robots(), ElementsAre(robot));
  EXPECT_THAT(store->list_maps(std::nullopt), ElementsAre(record));
  expect_map_contents(*store, record, map);
}

TEST_P(StorageMaps, SameRobotAndParamsHashReturnsTheExistingMap) {
  const auto opened = db_->open();
  Store& store = *opened;
  const RobotRecord robot = store.put_robot(make_robot("arm"));
  const NewMap map = make_map(robot.id, "p", 3, 1000, 1);
  const MapRecord first = store.put_map(map);
  // Same identity, different content: the stored map wins and nothing is written.
  const NewMap again = make_map(robot.id, "p", 1, 10, 2);
  EXPECT_EQ(store.put_map(again), first);
  EXPECT_EQ(store.read_blobs(first.id, "samples"), blobs_of_kind(map, "samples"));
  EXPECT_EQ(store.list_maps(robot.id).size(), 1u);
  EXPECT_EQ(db_->query_int("SELECT count(*) FROM map_blobs"), 4);
}

TEST_P(StorageMaps, ParamsHashIsPerRobot) {
  const auto opened = db_->open();
  Store& store = *opened;
  const RobotRecord a = store.put_robot(make_robot("a", 1));
  const RobotRecord b = store.put_robot(make_robot("b", 2));
  const MapRecord on_a = store.put_map(make_map(a.id, "p", 1, 10, 1));
  const MapRecord on_b = store.put_map(make_map(b.id, "p", 1, 10, 2));
  const MapRecord second_on_a = store.put_map(make_map(a.id, "q", 1, 10, 3));
  EXPECT_NE(on_a.id, on_b.id);
  EXPECT_EQ(store.find_map(b.id, "p"), on_b);
  EXPECT_EQ(store.find_map(b.id, "q"), std::nullopt);
  EXPECT_THAT(store.list_maps(a.id), ElementsAre(on_a, second_on_a));
  EXPECT_THAT(store.list_maps(std::nullopt), ElementsAre(on_a, on_b, second_on_a));
}

TEST_P(StorageMaps, DeleteRemovesTheMapAndItsBlobs) {
  const auto opened = db_->open();
  Store& store = *opened;
  const RobotRecord robot = store.put_robot(make_robot("arm"));
  const MapRecord doomed = store.put_map(make_map(robot.id, "p", 3, 100, 1));
  const MapRecord kept = store.put_map(make_map(robot.id, "q", 3, 100, 2));
  EXPECT_TRUE(store.delete_map(doomed.id));
  EXPECT_FALSE(store.delete_map(doomed.id));
  EXPECT_EQ(store.get_map(doomed.id), std::nullopt);
  EXPECT_THAT(store.list_maps(robot.id), ElementsAre(kept));
  EXPECT_STORAGE_ERROR(store.read_blobs(doomed.id, "samples"), ErrorKind::kNotFound,
                       "read blobs: map " + std::to_string(doomed.id) + " not found");
  EXPECT_STORAGE_ERROR(store.verify_map(doomed.id), ErrorKind::kNotFound,
                       "verify map: map " + std::to_string(doomed.id) + " not found");
  EXPECT_EQ(db_->query_int("SELECT count(*) FROM map_blobs"), 4);
  EXPECT_TRUE(store.get_robot(robot.id).has_value());
}

TEST_P(StorageMaps, UnknownRobotIsNotFound) {
  const auto opened = db_->open();
  Store& store = *opened;
  EXPECT_STORAGE_ERROR(store.put_map(make_map(42, "p", 1, 10, 1)), ErrorKind::kNotFound,
                       "put map: robot 42 not found");
  EXPECT_THAT(store.list_maps(std::nullopt), IsEmpty());
}

TEST_P(StorageMaps, InvalidMapsAreRefused) {
  const auto opened = db_->open();
  Store& store = *opened;
  const RobotRecord robot = store.put_robot(make_robot("arm"));
  const auto refused = [&](auto change, const std::string& message) {
    NewMap map = make_map(robot.id, "p", 2, 10, 1);
    change(map);
    EXPECT_STORAGE_ERROR(store.put_map(map), ErrorKind::kInvalidArgument, message);
  };
  refused([](NewMap& m) { m.params_hash.clear(); }, "put map: params_hash must not be empty");
  refused([](NewMap& m) { m.sample_count = -1; },
          "put map: sample_count must not be negative (got -1)");
  refused([](NewMap& m) { m.blobs[0].kind.clear(); }, "put map: blob kind must not be empty");
  refused([](NewMap& m) { m.blobs[0].kind = std::string("a\0b", 3); },
          "put map: blob kind must not contain NUL bytes");
  refused([](NewMap& m) { m.blobs[0].seq = -3; },
          "put map: blob (kind 'samples', seq -3) has a negative seq");
  refused([](NewMap& m) { m.blobs[1].seq = 0; }, "put map: duplicate blob (kind 'samples', seq 0)");
  EXPECT_THAT(store.list_maps(std::nullopt), IsEmpty());
}

// The documented formula, computed independently of map_checksum(): seq sorts numerically
// (9 before 10) and kinds byte-wise ("B" before "a").
TEST(StorageMapChecksum, ChecksumFollowsTheDocumentedFormula) {
  const std::vector<Blob> blobs = {{"a", 10, "x"}, {"a", 9, "y"}, {"B", 0, ""}};
  const std::string expected = sha256_hex(std::string("B\0"
                                                      "0\0",
                                                      4) +
                                          sha256_hex("") + "\n" +
                                          std::string("a\0"
                                                      "9\0",
                                                      4) +
                                          sha256_hex("y") + "\n" +
                                          std::string("a\0"
                                                      "10\0",
                                                      5) +
                                          sha256_hex("x") + "\n");
  EXPECT_EQ(map_checksum(blobs), expected);
  EXPECT_EQ(map_checksum(std::vector<Blob>{}), sha256_hex(""));
}

// A failure inside put_map's transaction (here the test hook throws) leaves nothing behind.
TEST_P(StorageMaps, FailedPutLeavesNoPartialMap) {
  std::vector<std::size_t> calls;
  std::size_t fail_at = 2;
  StoreOptions options;
  options.test_after_blob_insert = [&](std::size_t inserted) {
    calls.push_back(inserted);
    if (inserted == fail_at) throw std::runtime_error("injected failure");
  };
  const auto opened = db_->open(options);
  Store& store = *opened;
  const RobotRecord robot = store.put_robot(make_robot("arm"));
  const NewMap map = make_map(robot.id, "p", 3, 1000, 1);
  EXPECT_THROW(store.put_map(map), std::runtime_error);
  EXPECT_THAT(calls, ElementsAre(1, 2));
  EXPECT_EQ(store.find_map(robot.id, "p"), std::nullopt);
  EXPECT_EQ(db_->query_int("SELECT count(*) FROM map_blobs"), 0);

  fail_at = 0;
  calls.clear();
  const MapRecord record = store.put_map(map);
  EXPECT_THAT(calls, ElementsAre(1, 2, 3, 4));
  EXPECT_EQ(store.read_blobs(record.id, "samples"), blobs_of_kind(map, "samples"));
}

// Refined extremes keep every double bit for bit, NaN (stored as NULL) included.
TEST_P(StorageMaps, RefinedExtremesRoundTrip) {
  const auto opened = db_->open();
  Store& store = *opened;
  const RobotRecord robot = store.put_robot(make_robot("arm"));
  NewMap map = make_map(robot.id, "refined", 1, 10, 1);
  RefinedExtremeRow a;
  a.cuboid = 2;
  a.direction = 1;
  a.figure = "mass_max";
  a.sampled = 0.1 + 0.2;
  a.sampled_sample = 17;
  a.refined = std::numeric_limits<double>::quiet_NaN();
  a.q = {1.0 / 3.0, -0.0, std::numeric_limits<double>::denorm_min(), 1e308};
  a.reference_point_m = {0.5, -1.25, std::numeric_limits<double>::infinity()};
  a.improved = true;
  a.evaluations = 123456789012;
  RefinedExtremeRow b = a;
  b.cuboid = 0;
  b.figure = "omega_free_max";
  b.sampled = std::numeric_limits<double>::quiet_NaN();
  b.refined = -2.5;
  b.q = {};
  b.improved = false;
  map.refined = {a, b};
  const MapRecord record = store.put_map(map);
  const std::vector<RefinedExtremeRow> rows = store.read_refined(record.id);
  ASSERT_EQ(rows.size(), 2u);
  const auto same_bits = [](double x, double y) {
    return std::bit_cast<std::uint64_t>(x) == std::bit_cast<std::uint64_t>(y) ||
           (std::isnan(x) && std::isnan(y));
  };
  for (const auto& [got, want] : {std::pair{rows[0], b}, std::pair{rows[1], a}}) {
    EXPECT_EQ(got.cuboid, want.cuboid);
    EXPECT_EQ(got.direction, want.direction);
    EXPECT_EQ(got.figure, want.figure);
    EXPECT_TRUE(same_bits(got.sampled, want.sampled)) << got.sampled;
    EXPECT_EQ(got.sampled_sample, want.sampled_sample);
    EXPECT_TRUE(same_bits(got.refined, want.refined)) << got.refined;
    ASSERT_EQ(got.q.size(), want.q.size());
    for (std::size_t i = 0; i < got.q.size(); ++i) EXPECT_TRUE(same_bits(got.q[i], want.q[i]));
    for (int i = 0; i < 3; ++i) {
      EXPECT_TRUE(same_bits(got.reference_point_m[i], want.reference_point_m[i]));
    }
    EXPECT_EQ(got.improved, want.improved);
    EXPECT_EQ(got.evaluations, want.evaluations);
  }
  EXPECT_STORAGE_ERROR(
      store.read_refined(record.id + 1), ErrorKind::kNotFound,
      "read refined extremes: map " + std::to_string(record.id + 1) + " not found");
}

// The per-cuboid figures (schema version 5): stored with the map, read back byte for byte,
// verified against their digest, deleted with the map.
TEST_P(StorageMaps, FiguresRoundTripAndAreVerified) {
  const auto opened = db_->open();
  Store& store = *opened;
  const RobotRecord robot = store.put_robot(make_robot("arm"));
  const MapRecord without = store.put_map(make_map(robot.id, "plain", 1, 10, 1));
  EXPECT_EQ(store.read_figures(without.id), std::nullopt);
  NewMap map = make_map(robot.id, "figures", 1, 10, 2);
  map.figures = random_bytes(4096, 7);
  map.figures[5] = '\0';
  const MapRecord record = store.put_map(map);
  EXPECT_EQ(store.read_figures(record.id), map.figures);
  EXPECT_EQ(record.checksum, map_checksum(map.blobs));  // the figures are apart from the blobs
  db_->execute("UPDATE map_figures SET sha256 = '" + std::string(64, '0') +
               "' WHERE map_id = " + std::to_string(record.id));
  EXPECT_STORAGE_ERROR(store.read_figures(record.id), ErrorKind::kCorrupt,
                       "read map figures: map " + std::to_string(record.id) +
                           " figures are corrupt: sha256 mismatch (stored " + std::string(64, '0') +
                           ", computed " + sha256_hex(map.figures) + ")");
  EXPECT_TRUE(store.delete_map(record.id));
  EXPECT_STORAGE_ERROR(store.read_figures(record.id), ErrorKind::kNotFound,
                       "read map figures: map " + std::to_string(record.id) + " not found");
  EXPECT_EQ(db_->query_int("SELECT count(*) FROM map_figures"), 0);
}

// The figure columns (schema version 6): stored with the map, read back by name in the order
// asked (a name the map lacks is left out; none asked: all, by name), each verified against its
// own digest, added once to a map stored without them, deleted with the map.
TEST_P(StorageMaps, FigureColumnsRoundTripAreVerifiedAndAddedOnce) {
  const auto opened = db_->open();
  Store& store = *opened;
  const RobotRecord robot = store.put_robot(make_robot("arm"));
  NewMap map = make_map(robot.id, "columns", 1, 10, 3);
  map.figure_columns = {{"cuboids", random_bytes(300, 1)},
                        {"b.median.0", std::string("SMV1\0\0", 6)},
                        {"a.min.1", random_bytes(200, 2)}};
  const MapRecord record = store.put_map(map);
  EXPECT_EQ(record.checksum, map_checksum(map.blobs));  // the columns are apart from the blobs
  EXPECT_THAT(store.read_figure_columns(record.id, {"a.min.1", "missing", "cuboids"}),
              ElementsAre(map.figure_columns[2], map.figure_columns[0]));
  EXPECT_THAT(store.read_figure_columns(record.id, {}),
              ElementsAre(map.figure_columns[2], map.figure_columns[1], map.figure_columns[0]));
  // A map with columns gets none added; one without gets them once.
  EXPECT_FALSE(store.add_figure_columns(record.id, {{"cuboids", "other"}}));
  const MapRecord plain = store.put_map(make_map(robot.id, "plain", 1, 10, 4));
  EXPECT_THAT(store.read_figure_columns(plain.id, {"cuboids"}), IsEmpty());
  EXPECT_STORAGE_ERROR(store.add_figure_columns(plain.id, {{"x", "1"}, {"x", "2"}}),
                       ErrorKind::kInvalidArgument,
                       "add map figure columns: duplicate figure column 'x'");
  EXPECT_STORAGE_ERROR(store.add_figure_columns(plain.id, {{"", "1"}}), ErrorKind::kInvalidArgument,
                       "add map figure columns: figure column name must not be empty");
  EXPECT_TRUE(store.add_figure_columns(plain.id, {{"cuboids", "c"}, {"v.max.0", "v"}}));
  EXPECT_FALSE(store.add_figure_columns(plain.id, {{"cuboids", "again"}}));
  EXPECT_THAT(store.read_figure_columns(plain.id, {}),
              ElementsAre(FigureColumn{"cuboids", "c"}, FigureColumn{"v.max.0", "v"}));
  EXPECT_EQ(store.get_map(plain.id), plain);  // record and checksum unchanged
  EXPECT_NO_THROW(store.verify_map(plain.id));
  EXPECT_FALSE(store.add_figure_columns(plain.id + 100, {{"cuboids", "c"}}));  // no such map
  // Each column is checked against its own digest, and only the columns read are.
  db_->execute("UPDATE map_figure_columns SET sha256 = '" + std::string(64, '0') +
               "' WHERE name = 'a.min.1' AND map_id = " + std::to_string(record.id));
  EXPECT_THAT(store.read_figure_columns(record.id, {"cuboids"}),
              ElementsAre(map.figure_columns[0]));
  EXPECT_STORAGE_ERROR(
      store.read_figure_columns(record.id, {"cuboids", "a.min.1"}), ErrorKind::kCorrupt,
      "read map figures: map " + std::to_string(record.id) +
          " figure column 'a.min.1' is corrupt: sha256 mismatch (stored " + std::string(64, '0') +
          ", computed " + sha256_hex(map.figure_columns[2].data) + ")");
  StoreOptions read_only;
  read_only.read_only = true;
  const auto reader = db_->open(read_only);
  EXPECT_STORAGE_ERROR(reader->add_figure_columns(plain.id, {{"cuboids", "c"}}),
                       ErrorKind::kReadOnly, "add map figure columns");
  EXPECT_TRUE(store.delete_map(record.id));
  EXPECT_STORAGE_ERROR(store.read_figure_columns(record.id, {"cuboids"}), ErrorKind::kNotFound,
                       "read map figures: map " + std::to_string(record.id) + " not found");
  EXPECT_TRUE(store.delete_map(plain.id));
  EXPECT_EQ(db_->query_int("SELECT count(*) FROM map_figure_columns"), 0);
}

TEST(StorageSqliteMaps, InMemoryStoresAreIndependent) {
  SqliteStore a(":memory:");
  SqliteStore b(":memory:");
  a.put_robot(make_robot("arm"));
  EXPECT_EQ(a.list_robots().size(), 1u);
  EXPECT_THAT(b.list_robots(), IsEmpty());
}

}  // namespace
}  // namespace safetymap::storage
