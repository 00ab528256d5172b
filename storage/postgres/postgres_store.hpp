#pragma once
// Store backed by a PostgreSQL database (libpq), with exactly the semantics of SqliteStore: the
// same schema versions and checks, per-blob SHA-256 verified on read, the map checksum, atomic
// put_map, a read-only mode. Several stores and processes (replicas) may share one database.
//
// Thread safety: every method may be called concurrently from any number of threads. Each call
// borrows a connection from a small pool (up to max_connections; more callers wait) and runs in
// its own transaction: reads in REPEATABLE READ READ ONLY (one consistent snapshot), writes in
// READ COMMITTED under a transaction-level advisory lock, so writes of every replica are
// serialised like SQLite's single writer and wait for it at most busy_timeout (then kBusy).
// Migrations run under their own advisory lock, so replicas starting at once migrate once.
// A connection that was lost is dropped from the pool; a read that lost its connection is retried
// once on a new one.
//
// Timeouts: every wait (for a pooled connection, to connect, for each statement) lasts at most
// until the thread's DatabaseDeadline (storage/deadline.hpp), or `timeout` when none is set,
// then the call fails kIo naming the database; the connection that missed it is dropped.
// The first such miss is reported to on_stall, and so is the next answer after it.
//
// Replicas: every write transaction also sends NOTIFY on the channel kChangeChannel (delivered
// only if it commits); watch_changes() runs a listener thread on a connection of its own, which
// reconnects with backoff (0.1 s doubling to 5 s), reporting kLost once when the connection
// is lost and kMissed once it listens again.
#include <chrono>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <string_view>

#include "storage/deadline.hpp"
#include "storage/store.hpp"

namespace safetymap::storage {

struct PostgresStoreOptions {
  /// Sessions are read-only: writes throw kReadOnly; the schema must already be current.
  bool read_only = false;
  /// Passed to libpq as its `password` keyword, apart from the DSN; empty: libpq's own sources
  /// (a password in the DSN, PGPASSWORD, PGPASSFILE). Never logged nor shown in an error.
  std::string password;
  /// How long a write waits for another writer's lock (lock_timeout) before kBusy.
  std::chrono::milliseconds busy_timeout{5000};
  /// Upper bound on pooled connections (= concurrent calls); more callers wait.
  std::size_t max_connections = 8;
  /// The bound of each wait of a call without a DatabaseDeadline (the change listener, the CLI).
  std::chrono::milliseconds timeout{30000};
  /// Prepared statements each connection keeps for reuse (storage/postgres/connection.hpp,
  /// Connection); 0: none.
  std::size_t statement_cache = 64;
  /// Told when the database stops answering in time and when it answers again; may be empty.
  /// Called on the thread that noticed, never with a lock of the store held.
  StallObserver on_stall;
  /// TEST ONLY. As in SqliteStoreOptions: called inside put_map's transaction after each blob
  /// insert, and inside every write transaction after each statement that changes rows.
  std::function<void(std::size_t blobs_inserted)> test_after_blob_insert;
  std::function<void(std::string_view step)> test_after_write;
};

class PostgresStore final : public Store {
 public:
  /// Connects to the database at dsn (a libpq URI or keyword string) and creates or migrates its
  /// schema. Throws StorageError: kIo (unreachable or login refused; names host, port and
  /// database, never the password), kSchemaTooNew, kIncompatibleSchema, kReadOnly.
  explicit PostgresStore(const std::string& dsn, PostgresStoreOptions options = {});
  ~PostgresStore() override;
  PostgresStore(const PostgresStore&) = delete;
  PostgresStore& operator=(const PostgresStore&) = delete;

  /// The LISTEN/NOTIFY channel of committed writes. Payloads: "<kind> <robot_id> <map_id>" with
  /// kind robot_stored, robot_deleted, map_stored or map_deleted.
  static constexpr std::string_view kChangeChannel = "safetymap_changes";

  /// "PostgreSQL host H port P dbname D", as errors name the database.
  const std::string& description() const;
  /// True when this store found the database empty and created the schema.
  bool created_schema() const;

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
  void watch_changes(std::function<void(const StoreChange&)> on_change) override;
  /// A session-level advisory lock (pg_try_advisory_lock) on a connection of its own, keyed by
  /// the robot and parameters: a replica that dies loses its connection and with it the claim.
  /// The holder publishes its progress as its session's application_name, which the waiters
  /// read from pg_stat_activity.
  std::unique_ptr<BuildClaim> claim_build(std::int64_t robot_id, std::string_view params_hash,
                                          const std::function<bool()>& cancelled,
                                          const BuilderProgress& builder_progress) override;
  /// One query each (id = ANY(...)).
  std::vector<std::int64_t> existing_robots(const std::vector<std::int64_t>& ids) const override;
  std::vector<std::int64_t> existing_maps(const std::vector<std::int64_t>& ids) const override;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace safetymap::storage
