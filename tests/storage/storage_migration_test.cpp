// Versioned schema: on every backend, creation at the current version, refusal of newer and of
// foreign schemas, opening of newer but compatible ones; on SQLite files, migration of a
// version-1 database (the fixture) and refusal without touching the file.
#include <cmath>
#include <limits>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "backends.hpp"
#include "storage/sqlite/sqlite_store.hpp"

namespace safetymap::storage {
namespace {

using test::TempDir;
using ::testing::ElementsAre;
using ::testing::IsEmpty;

const std::string kFixture =
    std::string(SAFETYMAP_SOURCE_DIR) + "/tests/storage/fixtures/schema_v1.sql";

void load_sql(const std::string& path, const std::string& sql_file) {
  Database db(path, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE);
  db.execute(test::read_file(sql_file), "load " + sql_file);
}

std::int64_t meta(const std::string& path, const std::string& key) {
  return test::query_int(path, "SELECT value FROM schema_meta WHERE key = '" + key + "'");
}

// Every schema object as (type, name, table, sql), to compare a migrated with a fresh database.
std::vector<std::string> schema_of(const std::string& path) {
  Database db(path, SQLITE_OPEN_READONLY);
  Statement statement(db,
                      "SELECT type || '|' || name || '|' || tbl_name || '|' || ifnull(sql, '') "
                      "FROM sqlite_master ORDER BY type, name",
                      "read schema");
  std::vector<std::string> rows;
  while (statement.step()) rows.push_back(statement.column_text(0));
  return rows;
}

void set_versions(const std::string& path, int schema_version, int compatible_version) {
  Database db(path, SQLITE_OPEN_READWRITE);
  Statement update(db, "UPDATE schema_meta SET value = ? WHERE key = ?", "set version");
  update.bind(1, schema_version).bind(2, "schema_version").run();
  update.reset();
  update.bind(1, compatible_version).bind(2, "compatible_version").run();
}

// The fixture's contents, spelled out independently of the fixture file.
const NewRobot kFixtureRobot{
    "fixture_arm",
    R"(<robot name="fixture_arm"><link name="base_link"/><link name="tool0"/><joint name="j1" type="revolute"><parent link="base_link"/><child link="tool0"/><axis xyz="0 0 1"/><limit lower="-3.14" upper="3.14" effort="150" velocity="3.2"/></joint></robot>)",
    "base_link", "tool0", R"({"payload_kg":2.5})"};

std::string bytes_0_to_63() {
  std::string bytes;
  for (int i = 0; i < 64; ++i) bytes.push_back(static_cast<char>(i));
  return bytes;
}

TEST(StorageSqliteMigration, Version1FixtureMigratesToTheCurrentVersionKeepingEveryRow) {
  TempDir dir;
  const std::string path = dir.file("v1.db");
  load_sql(path, kFixture);
  ASSERT_EQ(meta(path, "schema_version"), 1);
  {
    SqliteStore store(path);

    const std::vector<RobotRecord> robots = store.list_robots();
    ASSERT_EQ(robots.size(), 2u);
    const RobotRecord& arm = robots[0];
    EXPECT_EQ(arm,
              (RobotRecord{1, "fixture_arm", kFixtureRobot.urdf, robot_content_hash(kFixtureRobot),
                           "base_link", "tool0", R"({"payload_kg":2.5})", 0}));
    // The v1 content hash is the one this build computes: same content, same robot.
    EXPECT_EQ(store.put_robot(kFixtureRobot), arm);
    EXPECT_EQ(robots[1].name, "spare_arm");
    EXPECT_EQ(robots[1].created_unix_ms, 0);  // unknown for rows older than version 2

    const std::vector<Blob> samples = {{"samples", 0, bytes_0_to_63()},
                                       {"samples", 1, std::string("\0\0\0\xff\xfe\0\x10\0", 8)}};
    const std::vector<Blob> summary = {
        {"summary", 0, std::string(R"({"max_force_n":140.5})") + '\0'}};
    std::vector<Blob> all = samples;
    all.insert(all.end(), summary.begin(), summary.end());
    const std::vector<Blob> empty = {{"samples", 0, ""}};

    EXPECT_THAT(store.list_maps(std::nullopt),
                ElementsAre(MapRecord{1, 1, R"({"samples":4,"seed":1})", "params-a", "complete", 4,
                                      0, map_checksum(all)},
                            MapRecord{2, 1, R"({"samples":0,"seed":2})", "params-b", "complete", 0,
                                      0, map_checksum(empty)}));
    EXPECT_EQ(store.read_blobs(1, "samples"), samples);
    EXPECT_EQ(store.read_blobs(1, "summary"), summary);
    EXPECT_EQ(store.read_blobs(2, "samples"), empty);
    EXPECT_NO_THROW(store.verify_map(1));
    EXPECT_NO_THROW(store.verify_map(2));

    // The migrated database takes new data; ids continue after the fixture's.
    const MapRecord added = store.put_map(test::make_map(2, "params-a", 1, 10, 1));
    EXPECT_EQ(added.id, 3);
    EXPECT_GT(added.created_unix_ms, 0);
  }
  EXPECT_EQ(meta(path, "schema_version"), 6);
  EXPECT_EQ(meta(path, "compatible_version"), 4);
  EXPECT_EQ(test::query_int(path, "SELECT count(*) FROM map_blobs"), 4 + 2);
  EXPECT_EQ(test::query_int(path, "SELECT count(*) FROM map_refined_extremes"), 0);
  EXPECT_EQ(test::query_int(path, "SELECT count(*) FROM robot_names"), 0);
  EXPECT_EQ(test::query_int(path, "SELECT count(*) FROM map_figures"), 0);

  // Identical schema to a database created by this build.
  const std::string fresh = dir.file("fresh.db");
  { SqliteStore store(fresh); }
  EXPECT_EQ(schema_of(path), schema_of(fresh));
  EXPECT_EQ(meta(fresh, "schema_version"), 6);

  // Opening again does not migrate again.
  const std::vector<std::string> before = schema_of(path);
  { SqliteStore store(path); }
  EXPECT_EQ(schema_of(path), before);
}

// Version 3 only adds map_refined_extremes: a version-2 database (here made by dropping it)
// keeps its maps and gains the table; refined rows go and come with their map.
TEST(StorageSqliteMigration, Version2GainsTheRefinedExtremesTable) {
  TempDir dir;
  const std::string path = dir.file("v2.db");
  RobotRecord robot;
  MapRecord plain;
  {
    SqliteStore store(path);
    robot = store.put_robot(test::make_robot("arm"));
    plain = store.put_map(test::make_map(robot.id, "plain", 1, 10, 1));
  }
  {
    Database db(path, SQLITE_OPEN_READWRITE);
    db.execute(
        "DROP TABLE map_refined_extremes; DROP TABLE robot_names; DROP TABLE map_figures; DROP "
        "TABLE map_figure_columns",
        "make a version-2 database");
  }
  set_versions(path, 2, 2);
  {
    SqliteStore store(path);
    EXPECT_THAT(store.list_maps(robot.id), ElementsAre(plain));
    EXPECT_THAT(store.read_refined(plain.id), IsEmpty());
    NewMap map = test::make_map(robot.id, "refined", 1, 10, 1);
    RefinedExtremeRow row;
    row.cuboid = 2;
    row.direction = 1;
    row.figure = "mass_max";
    row.sampled = 3.5;
    row.sampled_sample = 7;
    row.refined = std::numeric_limits<double>::infinity();
    row.q = {0.1, -0.2, 1e-300};
    row.reference_point_m = {0.5, 0.25, -0.125};
    row.improved = true;
    row.evaluations = 42;
    RefinedExtremeRow unknown = row;
    unknown.figure = "omega_free_max";
    unknown.sampled = std::numeric_limits<double>::quiet_NaN();
    map.refined = {row, unknown};
    const MapRecord stored = store.put_map(map);
    const std::vector<RefinedExtremeRow> back = store.read_refined(stored.id);
    ASSERT_EQ(back.size(), 2u);
    EXPECT_EQ(back[0].figure, "mass_max");
    EXPECT_EQ(back[0].sampled, 3.5);
    EXPECT_EQ(back[0].refined, row.refined);
    EXPECT_EQ(back[0].q, row.q);
    EXPECT_EQ(back[0].reference_point_m, row.reference_point_m);
    EXPECT_TRUE(back[0].improved);
    EXPECT_EQ(back[0].evaluations, 42);
    EXPECT_TRUE(std::isnan(back[1].sampled));
    EXPECT_TRUE(store.delete_map(stored.id));
    EXPECT_STORAGE_ERROR(store.read_refined(stored.id), ErrorKind::kNotFound,
                         "read refined extremes: map " + std::to_string(stored.id) + " not found");
  }
  EXPECT_EQ(meta(path, "schema_version"), 6);
  EXPECT_EQ(test::query_int(path, "SELECT count(*) FROM map_refined_extremes"), 0);
}

TEST(StorageSqliteMigration, NewerSchemaIsRefusedAndTheFileIsUntouched) {
  TempDir dir;
  const std::string path = dir.file("future.db");
  {
    SqliteStore store(path);
    store.put_robot(test::make_robot("arm"));
  }
  set_versions(path, 7, 7);
  const std::string before = test::file_sha256(path);
  const auto entries = [&] {
    return std::distance(std::filesystem::directory_iterator(dir.path()), {});
  };
  ASSERT_EQ(entries(), 1);

  const std::string message = "open " + path +
                              ": database schema version 7 is newer than this build supports (6); "
                              "upgrade safetymapd";
  EXPECT_STORAGE_ERROR(SqliteStore store(path), ErrorKind::kSchemaTooNew, message);
  EXPECT_EQ(test::file_sha256(path), before);
  EXPECT_EQ(entries(), 1);  // not even a -wal or -shm file is left behind

  SqliteStoreOptions read_only;
  read_only.read_only = true;
  EXPECT_STORAGE_ERROR(SqliteStore store(path, read_only), ErrorKind::kSchemaTooNew, message);
  EXPECT_EQ(test::file_sha256(path), before);
  // A read-only connection to a WAL database cannot delete the (empty) -wal file it needed.
  EXPECT_EQ(std::filesystem::file_size(path + "-wal"), 0u);
  EXPECT_EQ(meta(path, "schema_version"), 7);
}

TEST(StorageSqliteMigration, ReadOnlyStoreDoesNotMigrate) {
  TempDir dir;
  const std::string path = dir.file("v1.db");
  load_sql(path, kFixture);
  const std::string before = test::file_sha256(path);
  SqliteStoreOptions options;
  options.read_only = true;
  EXPECT_STORAGE_ERROR(SqliteStore store(path, options), ErrorKind::kIncompatibleSchema,
                       "open " + path +
                           ": database schema version 1 is older than this build (6) and the "
                           "store is read-only; open it read-write once to migrate");
  EXPECT_EQ(test::file_sha256(path), before);
}

// A migration that fails half-way (here the column it adds already exists) rolls back entirely.
TEST(StorageSqliteMigration, FailedMigrationLeavesTheDatabaseAtItsOldVersion) {
  TempDir dir;
  const std::string path = dir.file("v1.db");
  load_sql(path, kFixture);
  {
    Database db(path, SQLITE_OPEN_READWRITE);
    db.execute("ALTER TABLE maps ADD COLUMN checksum TEXT", "tamper");
  }
  EXPECT_STORAGE_ERROR(SqliteStore store(path), ErrorKind::kInternal,
                       "migrate schema to version 2: duplicate column name: checksum");
  EXPECT_EQ(meta(path, "schema_version"), 1);
  // The ALTER TABLE robots that ran before the failure was rolled back too.
  EXPECT_EQ(test::query_int(path,
                            "SELECT count(*) FROM pragma_table_info('robots') "
                            "WHERE name = 'created_unix_ms'"),
            0);
  EXPECT_EQ(test::query_int(path, "SELECT count(*) FROM map_blobs"), 4);
}

TEST(StorageSqliteMigration, NewDatabaseStartsEmptyAtTheCurrentVersion) {
  TempDir dir;
  const std::string path = dir.file("new.db");
  {
    SqliteStore store(path);
    EXPECT_THAT(store.list_robots(), IsEmpty());
  }
  EXPECT_EQ(meta(path, "schema_version"), SqliteStore::schema_version());
  Database db(path, SQLITE_OPEN_READONLY);
  EXPECT_EQ(db.query_text("PRAGMA journal_mode", "check"), "wal");
}

// The same versions and checks on every backend.
class StorageSchemaVersions : public test::BackendTest {
 protected:
  std::int64_t meta(const std::string& key) const {
    return db_->query_int("SELECT value FROM schema_meta WHERE key = '" + key + "'");
  }
  void set_versions(int schema_version, int compatible_version) const {
    db_->execute("UPDATE schema_meta SET value = " + std::to_string(schema_version) +
                 " WHERE key = 'schema_version'");
    db_->execute("UPDATE schema_meta SET value = " + std::to_string(compatible_version) +
                 " WHERE key = 'compatible_version'");
  }
  static StoreOptions read_only() {
    StoreOptions options;
    options.read_only = true;
    return options;
  }
};
SAFETYMAP_ON_EVERY_BACKEND(StorageSchemaVersions);

TEST_P(StorageSchemaVersions, NewDatabaseStartsEmptyAtTheCurrentVersion) {
  const OpenedStore opened = open_store(db_->spec(), {});
  EXPECT_TRUE(opened.created);
  EXPECT_THAT(opened.store->list_robots(), IsEmpty());
  EXPECT_EQ(meta("schema_version"), 6);
  EXPECT_EQ(meta("compatible_version"), 4);
  EXPECT_FALSE(open_store(db_->spec(), {}).created);
}

TEST_P(StorageSchemaVersions, NewerSchemaIsRefusedAndLeftAlone) {
  db_->open()->put_robot(test::make_robot("arm"));
  set_versions(7, 7);
  const std::string message = "open " + db_->where() +
                              ": database schema version 7 is newer than this build supports (6); "
                              "upgrade safetymapd";
  EXPECT_STORAGE_ERROR(db_->open(), ErrorKind::kSchemaTooNew, message);
  EXPECT_STORAGE_ERROR(db_->open(read_only()), ErrorKind::kSchemaTooNew, message);
  EXPECT_EQ(meta("schema_version"), 7);
  EXPECT_EQ(db_->query_int("SELECT count(*) FROM robots"), 1);
}

TEST_P(StorageSchemaVersions, NewerButCompatibleSchemaOpensUnchanged) {
  const RobotRecord robot = db_->open()->put_robot(test::make_robot("arm"));
  set_versions(7, 4);  // a future additive version that this build may still use
  {
    const auto store = db_->open();
    EXPECT_THAT(store->list_robots(), ElementsAre(robot));
    store->put_map(test::make_map(robot.id, "p", 1, 10, 1));
  }
  EXPECT_THAT(db_->open(read_only())->list_robots(), ElementsAre(robot));
  EXPECT_EQ(meta("schema_version"), 7);  // never downgraded
  EXPECT_EQ(meta("compatible_version"), 4);
}

// Version 4 only adds robot_names: a version-3 database (here made by dropping it) keeps its
// robots and maps, gains the table and becomes unsafe for version-3 code (compatible 4).
TEST_P(StorageSchemaVersions, Version3GainsRobotNames) {
  RobotRecord robot;
  MapRecord map;
  {
    const auto store = db_->open();
    robot = store->put_robot(test::make_robot("arm"));
    map = store->put_map(test::make_map(robot.id, "p", 1, 10, 1));
  }
  db_->execute("DROP TABLE map_figure_columns");
  db_->execute("DROP TABLE map_figures");
  db_->execute("DROP TABLE robot_names");
  set_versions(3, 2);
  {
    const auto store = db_->open();
    EXPECT_THAT(store->list_robots(), ElementsAre(robot));
    EXPECT_THAT(store->list_maps(robot.id), ElementsAre(map));
    const RobotRecord named = store->put_robot(test::make_robot("cell7"));
    EXPECT_EQ(named.id, robot.id);
    EXPECT_THAT(named.other_names, ElementsAre("cell7"));
    EXPECT_EQ(store->find_robot_by_name("cell7"), named);
    EXPECT_EQ(store->find_map(robot.id, "p"), map);  // the maps are the robot's, by any name
  }
  EXPECT_EQ(meta("schema_version"), 6);
  EXPECT_EQ(meta("compatible_version"), 4);
  EXPECT_EQ(db_->query_int("SELECT count(*) FROM robot_names"), 1);
}

// Version 5 only adds map_figures: a version-4 database (here made by dropping it) keeps its maps,
// which have no figures; a map stored now keeps its own; compatible_version stays 4.
TEST_P(StorageSchemaVersions, Version4GainsMapFiguresAndStaysCompatible) {
  RobotRecord robot;
  MapRecord old_map;
  {
    const auto store = db_->open();
    robot = store->put_robot(test::make_robot("arm"));
    old_map = store->put_map(test::make_map(robot.id, "p", 1, 10, 1));
  }
  db_->execute("DROP TABLE map_figure_columns");
  db_->execute("DROP TABLE map_figures");
  set_versions(4, 4);
  {
    const auto store = db_->open();
    EXPECT_THAT(store->list_maps(robot.id), ElementsAre(old_map));
    EXPECT_EQ(store->read_figures(old_map.id), std::nullopt);
    NewMap with_figures = test::make_map(robot.id, "q", 1, 10, 1);
    with_figures.figures = std::string("SMF1\0figures", 12);
    const MapRecord stored = store->put_map(with_figures);
    EXPECT_EQ(store->read_figures(stored.id), with_figures.figures);
    EXPECT_NO_THROW(store->verify_map(stored.id));
  }
  EXPECT_EQ(meta("schema_version"), 6);
  EXPECT_EQ(meta("compatible_version"), 4);
  EXPECT_EQ(db_->query_int("SELECT count(*) FROM map_figures"), 1);
}

// Version 6 only adds map_figure_columns: a version-5 database (here made by dropping it) keeps
// its maps and their version-5 figures, which have no columns until they are added; a map stored
// now keeps its columns; compatible_version stays 4 (older code ignores the table).
TEST_P(StorageSchemaVersions, Version5GainsFigureColumnsAndStaysCompatible) {
  RobotRecord robot;
  MapRecord old_map;
  NewMap old_row;
  {
    const auto store = db_->open();
    robot = store->put_robot(test::make_robot("arm"));
    old_row = test::make_map(robot.id, "p", 1, 10, 1);
    old_row.figures = std::string("SMF1\0figures", 12);
    old_map = store->put_map(old_row);
  }
  db_->execute("DROP TABLE map_figure_columns");
  set_versions(5, 4);
  {
    const auto store = db_->open();
    EXPECT_THAT(store->list_maps(robot.id), ElementsAre(old_map));
    EXPECT_EQ(store->read_figures(old_map.id), old_row.figures);
    EXPECT_THAT(store->read_figure_columns(old_map.id, {}), IsEmpty());
    EXPECT_TRUE(store->add_figure_columns(old_map.id, {{"cuboids", "c"}}));
    EXPECT_EQ(store->get_map(old_map.id), old_map);
    NewMap with_columns = test::make_map(robot.id, "q", 1, 10, 2);
    with_columns.figure_columns = {{"cuboids", std::string("SMC1\0", 5)}};
    const MapRecord stored = store->put_map(with_columns);
    EXPECT_EQ(store->read_figure_columns(stored.id, {"cuboids"}), with_columns.figure_columns);
    EXPECT_EQ(store->read_figures(stored.id), std::nullopt);
    EXPECT_NO_THROW(store->verify_map(stored.id));
  }
  EXPECT_EQ(meta("schema_version"), 6);
  EXPECT_EQ(meta("compatible_version"), 4);
  EXPECT_EQ(db_->query_int("SELECT count(*) FROM map_figure_columns"), 2);
}

TEST_P(StorageSchemaVersions, MissingVersionIsRefused) {
  db_->open();
  db_->execute("DELETE FROM schema_meta WHERE key = 'compatible_version'");
  EXPECT_STORAGE_ERROR(db_->open(), ErrorKind::kIncompatibleSchema,
                       "open " + db_->where() + ": schema_meta has no compatible_version");
}

TEST_P(StorageSchemaVersions, ForeignDatabaseIsRefusedAndLeftAlone) {
  db_->execute("CREATE TABLE other_app (x INTEGER)");
  EXPECT_STORAGE_ERROR(
      db_->open(), ErrorKind::kIncompatibleSchema,
      "open " + db_->where() + ": not a safetymap database (it has tables but no schema_meta)");
  EXPECT_EQ(db_->query_int("SELECT count(*) FROM other_app"), 0);
}

TEST_P(StorageSchemaVersions, ReadOnlyStoreNeedsAnExistingCurrentSchema) {
  db_->execute("SELECT 1");  // an empty database (SQLite: creates the file)
  EXPECT_STORAGE_ERROR(db_->open(read_only()), ErrorKind::kIncompatibleSchema,
                       "open " + db_->where() +
                           ": database schema version 0 is older than this build (6) and the "
                           "store is read-only; open it read-write once to migrate");
}

}  // namespace
}  // namespace safetymap::storage
