#include "storage/sqlite/migrations.hpp"

#include <spdlog/spdlog.h>

#include <iterator>
#include <string>
#include <vector>

#include "storage/store.hpp"

namespace safetymap::storage::schema {
namespace {

// Version 1. Never edit: databases in the field were created from exactly this text (and the
// fixture tests/storage/fixtures/schema_v1.sql copies it). map_blobs keeps its rowid because
// WITHOUT ROWID tables are a poor fit for large rows.
constexpr std::string_view kSchemaV1 = R"sql(
CREATE TABLE schema_meta (
  key TEXT PRIMARY KEY NOT NULL,
  value INTEGER NOT NULL
);
CREATE TABLE robots (
  id INTEGER PRIMARY KEY AUTOINCREMENT,
  name TEXT NOT NULL UNIQUE,
  urdf TEXT NOT NULL,
  content_hash TEXT NOT NULL UNIQUE,
  base_link TEXT NOT NULL,
  tip_link TEXT NOT NULL,
  overrides_json TEXT NOT NULL
);
CREATE TABLE maps (
  id INTEGER PRIMARY KEY AUTOINCREMENT,
  robot_id INTEGER NOT NULL REFERENCES robots(id) ON DELETE CASCADE,
  params_json TEXT NOT NULL,
  params_hash TEXT NOT NULL,
  status TEXT NOT NULL CHECK (status IN ('complete')),
  sample_count INTEGER NOT NULL CHECK (sample_count >= 0),
  UNIQUE (robot_id, params_hash)
);
CREATE TABLE map_blobs (
  map_id INTEGER NOT NULL REFERENCES maps(id) ON DELETE CASCADE,
  kind TEXT NOT NULL,
  seq INTEGER NOT NULL,
  sha256 TEXT NOT NULL,
  data BLOB NOT NULL,
  PRIMARY KEY (map_id, kind, seq)
);
)sql";

void migrate_to_v1(Database& db) {
  db.execute(kSchemaV1, "migrate schema to version 1");
}

// Version 2: creation times (0 = unknown, for older rows) and a per-map checksum over its blob
// checksums, backfilled here from the stored blob checksums.
void migrate_to_v2(Database& db) {
  db.execute(R"sql(
ALTER TABLE robots ADD COLUMN created_unix_ms INTEGER NOT NULL DEFAULT 0;
ALTER TABLE maps ADD COLUMN created_unix_ms INTEGER NOT NULL DEFAULT 0;
ALTER TABLE maps ADD COLUMN checksum TEXT NOT NULL DEFAULT '';
)sql",
             "migrate schema to version 2");

  std::vector<std::int64_t> map_ids;
  Statement select_maps(db, "SELECT id FROM maps ORDER BY id", "migrate schema to version 2");
  while (select_maps.step()) map_ids.push_back(select_maps.column_int64(0));

  Statement select_blobs(db, "SELECT kind, seq, sha256 FROM map_blobs WHERE map_id = ?",
                         "migrate schema to version 2: read blob checksums");
  Statement update_map(db, "UPDATE maps SET checksum = ? WHERE id = ?",
                       "migrate schema to version 2: write map checksum");
  for (const std::int64_t id : map_ids) {
    std::vector<BlobDigest> digests;
    select_blobs.bind(1, id);
    while (select_blobs.step()) {
      digests.push_back(
          {select_blobs.column_text(0), select_blobs.column_int64(1), select_blobs.column_text(2)});
    }
    select_blobs.reset();
    update_map.bind(1, map_checksum(std::move(digests))).bind(2, id).run();
    update_map.reset();
  }
}

// Version 3: the refined extremes of a map (one row per cuboid, direction and figure), written
// in the map's transaction. Version-2 code may still read and write (it ignores the table, and a
// map it stores has no refined rows), so compatible_version stays 2.
void migrate_to_v3(Database& db) {
  db.execute(R"sql(
CREATE TABLE map_refined_extremes (
  map_id INTEGER NOT NULL REFERENCES maps(id) ON DELETE CASCADE,
  cuboid INTEGER NOT NULL CHECK (cuboid >= 0),
  direction INTEGER NOT NULL CHECK (direction >= 0),
  figure TEXT NOT NULL
    CHECK (figure IN ('mass_max', 'mass_min', 'omega_zero_max', 'omega_free_max')),
  sampled REAL,
  sampled_sample INTEGER NOT NULL,
  refined REAL,
  q BLOB NOT NULL,
  reference_point_x REAL NOT NULL,
  reference_point_y REAL NOT NULL,
  reference_point_z REAL NOT NULL,
  improved INTEGER NOT NULL CHECK (improved IN (0, 1)),
  evaluations INTEGER NOT NULL,
  PRIMARY KEY (map_id, cuboid, direction, figure)
);
)sql",
             "migrate schema to version 3");
}

// Version 4: a robot's other names (one content is one robot, under several names). Names are
// unique regardless of ASCII case across robots.name and robot_names.name; put_robot checks it
// across both tables in its write transaction, the index within this one. Older code does not
// know these names and could give one to another robot, so compatible_version becomes 4.
void migrate_to_v4(Database& db) {
  db.execute(R"sql(
CREATE TABLE robot_names (
  name TEXT NOT NULL,
  robot_id INTEGER NOT NULL REFERENCES robots(id) ON DELETE CASCADE
);
CREATE UNIQUE INDEX robot_names_name ON robot_names(name COLLATE NOCASE);
CREATE INDEX robot_names_robot ON robot_names(robot_id);
)sql",
             "migrate schema to version 4");
}

// Version 5: a map's per-cuboid figures (one opaque row per map, its SHA-256 beside it), written
// in the map's transaction. Maps stored before have none; compatible_version stays 4.
void migrate_to_v5(Database& db) {
  db.execute(R"sql(
CREATE TABLE map_figures (
  map_id INTEGER PRIMARY KEY NOT NULL REFERENCES maps(id) ON DELETE CASCADE,
  sha256 TEXT NOT NULL,
  data BLOB NOT NULL
);
)sql",
             "migrate schema to version 5");
}

// Version 6: a map's per-cuboid figures as columns (one row per column, each with its SHA-256), so
// that a view reads only its own. Written in the map's transaction, or added once to a map stored
// before (Store::add_figure_columns). map_figures stays for maps stored by older code; version-4
// and version-5 code may still read and write, so compatible_version stays 4.
void migrate_to_v6(Database& db) {
  db.execute(R"sql(
CREATE TABLE map_figure_columns (
  map_id INTEGER NOT NULL REFERENCES maps(id) ON DELETE CASCADE,
  name TEXT NOT NULL,
  sha256 TEXT NOT NULL,
  data BLOB NOT NULL,
  PRIMARY KEY (map_id, name)
);
)sql",
             "migrate schema to version 6");
}

// Entry i brings a database to version i + 1.
constexpr void (*kMigrations[])(Database&) = {migrate_to_v1, migrate_to_v2, migrate_to_v3,
                                              migrate_to_v4, migrate_to_v5, migrate_to_v6};
static_assert(std::size(kMigrations) == kCurrentVersion);

int read_meta_int(Database& db, std::string_view key) {
  Statement statement(db, "SELECT value FROM schema_meta WHERE key = ?", "read schema version");
  statement.bind(1, key);
  if (!statement.step() || statement.column_is_null(0)) {
    throw StorageError(ErrorKind::kIncompatibleSchema,
                       "open " + db.path() + ": schema_meta has no " + std::string(key));
  }
  return static_cast<int>(statement.column_int64(0));
}

void write_meta_int(Database& db, std::string_view key, int value) {
  Statement statement(db,
                      "INSERT INTO schema_meta(key, value) VALUES(?, ?) "
                      "ON CONFLICT(key) DO UPDATE SET value = excluded.value",
                      "write schema version");
  statement.bind(1, key).bind(2, value).run();
}

}  // namespace

std::optional<Versions> read_versions(Database& db) {
  Statement tables(db,
                   "SELECT count(*), count(*) FILTER (WHERE name = 'schema_meta') "
                   "FROM sqlite_master WHERE type = 'table'",
                   "open " + db.path() + ": read schema");
  tables.step();
  if (tables.column_int64(0) == 0) return std::nullopt;  // a new, empty database
  if (tables.column_int64(1) == 0) {
    throw StorageError(
        ErrorKind::kIncompatibleSchema,
        "open " + db.path() + ": not a safetymap database (it has tables but no schema_meta)");
  }
  return Versions{read_meta_int(db, "schema_version"), read_meta_int(db, "compatible_version")};
}

void check_supported(const Database& db, const std::optional<Versions>& versions) {
  check_supported("open " + db.path(), versions);
}

int migrate(Database& db) {
  // Re-read the versions under the write lock: another process may have migrated meanwhile.
  Transaction transaction(db, Transaction::Mode::kImmediate, "migrate schema");
  const std::optional<Versions> versions = read_versions(db);
  check_supported(db, versions);
  const int from = versions ? versions->schema_version : 0;
  if (from >= kCurrentVersion) return from;  // current, or newer but compatible: leave it

  for (int version = from + 1; version <= kCurrentVersion; ++version) {
    kMigrations[version - 1](db);
  }
  write_meta_int(db, "schema_version", kCurrentVersion);
  write_meta_int(db, "compatible_version", kCurrentCompatibleVersion);
  transaction.commit();
  if (from > 0)
    spdlog::info("{}: migrated schema from version {} to {}", db.path(), from, kCurrentVersion);
  return from;
}

}  // namespace safetymap::storage::schema
