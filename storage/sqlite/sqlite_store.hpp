#pragma once
// Store backed by one SQLite file (or ":memory:").
//
// Thread safety: every method may be called concurrently from any number of threads. Writes go
// through one writer connection guarded by a mutex and run as BEGIN IMMEDIATE transactions;
// reads borrow a read-only connection from a small pool and run in their own (WAL snapshot)
// transaction, so readers never wait for writers. Several stores or processes may open the same
// file; writers then queue on SQLite's lock for up to busy_timeout. Do not fork() while a store
// is open and use it in the child. An in-memory store serializes reads on its single connection.
#include <chrono>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <string_view>

#include "storage/store.hpp"

namespace safetymap::storage {

struct SqliteStoreOptions {
  /// Open SQLITE_OPEN_READONLY: writes throw kReadOnly; the schema must already be current.
  bool read_only = false;
  /// Create the file if it does not exist (read-write stores only).
  bool create_if_missing = true;
  /// How long a connection waits for a lock held by another connection before kBusy.
  std::chrono::milliseconds busy_timeout{5000};
  /// Upper bound on pooled read connections (= concurrent reads); more readers wait.
  std::size_t max_read_connections = 8;
  /// When > 0, the database may not grow beyond about this many bytes: writes fail with kFull.
  /// A file already bigger keeps its size as the limit (SQLite cannot lower max_page_count).
  std::int64_t max_size_bytes = 0;
  /// How kFull messages name max_size_bytes (a server passes the flag that set it).
  std::string max_size_name = "max_size_bytes";
  /// Run PRAGMA integrity_check at open and refuse a damaged file. Reads the whole file.
  bool check_integrity = true;
  /// Prepared statements each connection keeps for reuse (storage/sqlite/database.hpp, Database);
  /// 0: none, every statement is prepared again (bench/store_bench's reference).
  std::size_t statement_cache = 64;
  /// TEST ONLY. Called inside put_map's transaction after each blob insert, with the number of
  /// blobs inserted so far (1-based). It may throw (the map is rolled back) or kill the process.
  std::function<void(std::size_t blobs_inserted)> test_after_blob_insert;
  /// TEST ONLY. Called inside every write transaction, before its commit, after each statement
  /// that changes rows: "insert robot", "insert map", "insert map blob", "delete robot",
  /// "delete map". It may throw (the transaction is rolled back) or kill the process.
  std::function<void(std::string_view step)> test_after_write;
};

class SqliteStore final : public Store {
 public:
  /// Opens (creating and migrating if needed) the database at path. Throws StorageError:
  /// kSchemaTooNew (file left untouched), kCorrupt (failed integrity check or not a database),
  /// kIncompatibleSchema, kReadOnly, kIo.
  explicit SqliteStore(const std::string& path, SqliteStoreOptions options = {});
  ~SqliteStore() override;
  SqliteStore(const SqliteStore&) = delete;
  SqliteStore& operator=(const SqliteStore&) = delete;

  /// The schema version this build reads and writes.
  static int schema_version();
  const std::string& path() const;

  RobotRecord put_robot(const NewRobot& robot) override;
  std::optional<RobotRecord> get_robot(std::int64_t id) const override;
  std::optional<RobotRecord> find_robot_by_name(std::string_view name) const override;
  std::optional<RobotRecord> find_robot_by_hash(std::string_view content_hash) const override;
  std::vector<RobotRecord> list_robots() const override;
  bool delete_robot(std::int64_t id) override;

  MapRecord put_map(const NewMap& map) override;
  std::optional<MapRecord> get_map(std::int64_t id) const override;
  std::optional<MapRecord> find_map(std::int64_t robot_id,
                                    std::string_view params_hash) const override;
  std::vector<MapRecord> list_maps(std::optional<std::int64_t> robot_id) const override;
  bool delete_map(std::int64_t id) override;

  std::vector<Blob> read_blobs(std::int64_t map_id, std::string_view kind) const override;
  std::vector<RefinedExtremeRow> read_refined(std::int64_t map_id) const override;
  std::optional<std::string> read_figures(std::int64_t map_id) const override;
  std::vector<FigureColumn> read_figure_columns(
      std::int64_t map_id, const std::vector<std::string>& names) const override;
  bool add_figure_columns(std::int64_t map_id, const std::vector<FigureColumn>& columns) override;
  void verify_map(std::int64_t map_id) const override;
  void check_writable(std::string_view operation) const override;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace safetymap::storage
