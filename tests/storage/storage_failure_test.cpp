// Tampered data (on every backend), and damaged, full, read-only and foreign SQLite files: each
// failure is reported clearly and leaves the stored data intact.
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <fstream>

#include "backends.hpp"
#include "storage/sqlite/sqlite_store.hpp"

namespace safetymap::storage {
namespace {

using test::blobs_of_kind;
using test::make_map;
using test::make_robot;
using test::TempDir;
using ::testing::ElementsAre;
using ::testing::HasSubstr;

// SQLite files: damaged, full, read-only, foreign.
class StorageSqliteFileFailures : public ::testing::Test {
 protected:
  // A store file with one robot and one map; returns the map.
  MapRecord populate() {
    SqliteStore store(path_);
    robot_ = store.put_robot(make_robot("arm"));
    return store.put_map(map_);
  }

  // Raw SQL on the file (creating it if needed), as an external tool or bit rot would.
  void tamper(const std::string& sql) {
    Database db = test::raw_connection(path_, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE);
    db.execute(sql, "tamper");
  }

  TempDir dir_;
  const std::string path_ = dir_.file("store.db");
  RobotRecord robot_;
  const NewMap map_ = make_map(1, "p", 3, 5000, 1);
};

// Raw SQL changes the stored bytes behind the store's back, as an external tool or bit rot would.
class StorageTampering : public test::BackendTest {
 protected:
  MapRecord populate() {
    const auto store = db_->open();
    store->put_robot(make_robot("arm"));
    return store->put_map(map_);
  }

  const NewMap map_ = make_map(1, "p", 3, 5000, 1);
};
SAFETYMAP_ON_EVERY_BACKEND(StorageTampering);

TEST_P(StorageTampering, TamperedBlobIsDetectedOnRead) {
  const MapRecord record = populate();
  const std::string tampered("\x00\x11\x22\x33", 4);
  db_->execute("UPDATE map_blobs SET data = " + db_->blob_literal(tampered) +
               " WHERE kind = 'samples' AND seq = 1");
  const auto store = db_->open();  // the database itself is still healthy
  EXPECT_STORAGE_ERROR(store->read_blobs(record.id, "samples"), ErrorKind::kCorrupt,
                       "read blobs: map " + std::to_string(record.id) +
                           " blob (kind 'samples', seq 1) is corrupt: sha256 mismatch (stored " +
                           sha256_hex(map_.blobs[1].data) + ", computed " + sha256_hex(tampered) +
                           ")");
  EXPECT_STORAGE_ERROR(store->verify_map(record.id), ErrorKind::kCorrupt,
                       "verify map: map " + std::to_string(record.id) +
                           " blob (kind 'samples', seq 1) is corrupt: sha256 mismatch");
  // Other kinds of the same map are unaffected.
  EXPECT_EQ(store->read_blobs(record.id, "summary"), blobs_of_kind(map_, "summary"));
}

TEST_P(StorageTampering, TamperedMapChecksumIsDetectedByVerify) {
  const MapRecord record = populate();
  // Consistently re-checksummed blob, but the map checksum no longer matches: a swapped blob.
  db_->execute("UPDATE map_blobs SET data = " + db_->blob_literal(std::string(1, '\0')) +
               ", sha256 = '" + sha256_hex(std::string(1, '\0')) +
               "' WHERE kind = 'samples' AND seq = 2");
  const auto store = db_->open();
  EXPECT_EQ(store->read_blobs(record.id, "samples").at(2).data, std::string(1, '\0'));
  EXPECT_STORAGE_ERROR(store->verify_map(record.id), ErrorKind::kCorrupt,
                       "verify map: map " + std::to_string(record.id) +
                           " is corrupt: map checksum mismatch (stored " + record.checksum);
}

TEST_F(StorageSqliteFileFailures, FailedIntegrityCheckRefusesToOpen) {
  populate();
  // Make an index disagree with its table, as corruption would: index robots.name, then make the
  // schema claim it indexes robots.urdf.
  {
    Database db = test::raw_connection(path_);
    db.execute("CREATE INDEX robots_by_name ON robots(name)", "tamper");
    db.execute("PRAGMA writable_schema = ON", "tamper");
    db.execute(
        "UPDATE sqlite_master SET sql = 'CREATE INDEX robots_by_name ON robots(urdf)' "
        "WHERE name = 'robots_by_name'",
        "tamper");
  }
  EXPECT_STORAGE_ERROR(SqliteStore store(path_), ErrorKind::kCorrupt,
                       "open " + path_ + ": integrity check failed: ");
  SqliteStoreOptions read_only;
  read_only.read_only = true;
  EXPECT_STORAGE_ERROR(SqliteStore store(path_, read_only), ErrorKind::kCorrupt,
                       "integrity check failed: ");
}

TEST_F(StorageSqliteFileFailures, GarbageFileIsRefused) {
  std::ofstream(path_, std::ios::binary) << std::string(8192, 'x');
  EXPECT_STORAGE_ERROR(SqliteStore store(path_), ErrorKind::kCorrupt,
                       "open " + path_ + ": read schema: file is not a database");
}

TEST_F(StorageSqliteFileFailures, ForeignDatabaseIsRefusedAndLeftAlone) {
  tamper("CREATE TABLE other_app (x INTEGER)");
  const std::string before = test::file_sha256(path_);
  EXPECT_STORAGE_ERROR(
      SqliteStore store(path_), ErrorKind::kIncompatibleSchema,
      "open " + path_ + ": not a safetymap database (it has tables but no schema_meta)");
  EXPECT_EQ(test::file_sha256(path_), before);
}

TEST_F(StorageSqliteFileFailures, MissingFileWithoutCreateIsAnIoError) {
  SqliteStoreOptions options;
  options.create_if_missing = false;
  EXPECT_STORAGE_ERROR(SqliteStore store(path_, options), ErrorKind::kIo,
                       "open " + path_ + ": unable to open database file");
  EXPECT_FALSE(std::filesystem::exists(path_));
}

// A size cap (PRAGMA max_page_count) stands in for a full disk: SQLite reports SQLITE_FULL the
// same way in both cases.
TEST_F(StorageSqliteFileFailures, FullDatabaseFailsCleanlyAndStaysUsable) {
  const MapRecord first = populate();
  SqliteStoreOptions options;
  options.max_size_bytes = 1 << 20;
  SqliteStore store(path_, options);
  const NewMap too_big = make_map(robot_.id, "too-big", 2, 1 << 20, 2);
  try {
    store.put_map(too_big);
    FAIL() << "put_map did not fail";
  } catch (const SqliteError& error) {  // the SQLite backend's error keeps its code
    EXPECT_EQ(error.kind(), ErrorKind::kFull);
    EXPECT_EQ(error.extended_code(), SQLITE_FULL);
    EXPECT_THAT(error.what(), HasSubstr("insert map blob: database or disk is full"));
    EXPECT_THAT(error.what(), HasSubstr("(database " + path_ +
                                        "); the database may not grow "
                                        "beyond 1048576 bytes (max_size_bytes)"));
  }
  EXPECT_EQ(store.find_map(robot_.id, "too-big"), std::nullopt);
  EXPECT_THAT(store.list_maps(std::nullopt), ElementsAre(first));
  EXPECT_EQ(store.read_blobs(first.id, "samples"), blobs_of_kind(map_, "samples"));
  EXPECT_NO_THROW(store.verify_map(first.id));
  // Still usable: a small write succeeds and is visible.
  const NewMap small = make_map(robot_.id, "small", 1, 100, 3);
  const MapRecord second = store.put_map(small);
  EXPECT_EQ(store.read_blobs(second.id, "samples"), blobs_of_kind(small, "samples"));
  EXPECT_EQ(test::query_int(path_, "SELECT count(*) FROM maps"), 2);
}

// Root ignores file modes, so the store is also opened with read_only (SQLITE_OPEN_READONLY).
TEST_F(StorageSqliteFileFailures, ReadOnlyFileServesReadsAndRefusesWrites) {
  const MapRecord record = populate();
  ASSERT_EQ(chmod(path_.c_str(), 0444), 0);
  const std::string before = test::file_sha256(path_);
  {
    SqliteStoreOptions options;
    options.read_only = true;
    SqliteStore store(path_, options);
    EXPECT_THAT(store.list_robots(), ElementsAre(robot_));
    EXPECT_EQ(store.get_map(record.id), record);
    EXPECT_EQ(store.read_blobs(record.id, "samples"), blobs_of_kind(map_, "samples"));
    EXPECT_NO_THROW(store.verify_map(record.id));

    EXPECT_STORAGE_ERROR(store.put_robot(make_robot("other", 9)), ErrorKind::kReadOnly,
                         "put robot: the database " + path_ + " is read-only (opened read-only)");
    EXPECT_STORAGE_ERROR(store.put_map(make_map(robot_.id, "q", 1, 10, 5)), ErrorKind::kReadOnly,
                         "put map: the database " + path_ + " is read-only (opened read-only)");
    EXPECT_STORAGE_ERROR(store.delete_map(record.id), ErrorKind::kReadOnly,
                         "delete map: the database " + path_ + " is read-only (opened read-only)");
    EXPECT_STORAGE_ERROR(
        store.delete_robot(robot_.id), ErrorKind::kReadOnly,
        "delete robot: the database " + path_ + " is read-only (opened read-only)");
    EXPECT_STORAGE_ERROR(store.check_writable("build map"), ErrorKind::kReadOnly,
                         "build map: the database " + path_ + " is read-only (opened read-only)");
    // An existing map or robot is still found without writing anything.
    EXPECT_EQ(store.put_map(map_), record);
    EXPECT_EQ(store.put_robot(make_robot("arm")), robot_);
  }
  EXPECT_EQ(test::file_sha256(path_), before);
  ASSERT_EQ(chmod(path_.c_str(), 0644), 0);
}

// Without root, SQLite silently opens a 0444 file read-only; the store refuses that instead of
// failing later on the first write. The check runs in a child switched to user "nobody".
TEST_F(StorageSqliteFileFailures, ReadWriteOpenOfAnUnwritableFileIsRefused) {
  populate();
  ASSERT_EQ(chmod(path_.c_str(), 0444), 0);
  ASSERT_EQ(chmod(dir_.path().c_str(), 0755), 0);
  const pid_t pid = fork();
  if (pid == 0) {
    if (getuid() == 0 && (setgid(65534) != 0 || setuid(65534) != 0)) _exit(3);
    try {
      SqliteStore store(path_);
    } catch (const StorageError& error) {
      const bool expected =
          error.kind() == ErrorKind::kReadOnly &&
          std::string_view(error.what()) ==
              "open " + path_ + ": the file is not writable; open the store with read_only";
      if (!expected) std::fprintf(stderr, "unexpected error: %s\n", error.what());
      _exit(expected ? 0 : 1);
    }
    _exit(2);
  }
  int status = 0;
  ASSERT_EQ(waitpid(pid, &status, 0), pid);
  ASSERT_TRUE(WIFEXITED(status));
  if (WEXITSTATUS(status) == 3) GTEST_SKIP() << "cannot switch to user nobody";
  EXPECT_EQ(WEXITSTATUS(status), 0) << "1: wrong error, 2: opened without error";
}

// A read-only reader of a WAL database needs the -shm file. Without it, in a directory it may not
// write, the open fails and says why. Runs in a child switched to user "nobody".
TEST_F(StorageSqliteFileFailures, ReadOnlyOpenWithoutAWritableDirectoryExplainsTheShmFile) {
  populate();
  ASSERT_FALSE(std::filesystem::exists(path_ + "-shm"));
  ASSERT_EQ(chmod(dir_.path().c_str(), 0755), 0);
  const pid_t pid = fork();
  if (pid == 0) {
    if (getuid() != 0 || setgid(65534) != 0 || setuid(65534) != 0) _exit(3);
    try {
      SqliteStoreOptions options;
      options.read_only = true;
      SqliteStore store(path_, options);
    } catch (const StorageError& error) {
      const bool expected =
          error.kind() == ErrorKind::kReadOnly &&
          std::string_view(error.what())
              .starts_with("open " + path_ + ": cannot read it read-only: " + path_ +
                           "-shm does not exist and cannot be created");
      if (!expected) std::fprintf(stderr, "unexpected error: %s\n", error.what());
      _exit(expected ? 0 : 1);
    }
    _exit(2);
  }
  int status = 0;
  ASSERT_EQ(waitpid(pid, &status, 0), pid);
  ASSERT_TRUE(WIFEXITED(status));
  if (WEXITSTATUS(status) == 3) GTEST_SKIP() << "needs root to switch to user nobody";
  EXPECT_EQ(WEXITSTATUS(status), 0) << "1: wrong error, 2: opened without error";
}

TEST_F(StorageSqliteFileFailures, ReadOnlyStoreNeedsAnExistingCurrentSchema) {
  SqliteStoreOptions options;
  options.read_only = true;
  EXPECT_STORAGE_ERROR(SqliteStore store(path_, options), ErrorKind::kIo,
                       "open " + path_ + ": unable to open database file");
  tamper("SELECT 1");  // creates an empty database file
  EXPECT_STORAGE_ERROR(SqliteStore store(path_, options), ErrorKind::kIncompatibleSchema,
                       "open " + path_ + ": database schema version 0 is older than this build (" +
                           std::to_string(SqliteStore::schema_version()) +
                           ") and the store is read-only; open it read-write once to migrate");
  EXPECT_STORAGE_ERROR(SqliteStore store(":memory:", options), ErrorKind::kInvalidArgument,
                       "open :memory:: an in-memory store cannot be read-only");
}

}  // namespace
}  // namespace safetymap::storage
