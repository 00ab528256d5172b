#include "storage/sqlite/sqlite_store.hpp"

#include <algorithm>
#include <bit>
#include <cmath>
#include <condition_variable>
#include <filesystem>
#include <limits>
#include <map>
#include <mutex>
#include <optional>
#include <tuple>
#include <type_traits>
#include <utility>
#include <vector>

#include "storage/sqlite/database.hpp"
#include "storage/sqlite/migrations.hpp"
#include "storage/store_rules.hpp"
#include "util/sha256.hpp"

namespace safetymap::storage {
namespace {

using rules::now_unix_ms;

// Each connection is used by one thread at a time (the store guarantees it), so SQLite's own
// per-connection mutex is unnecessary.
constexpr int kConnectionFlags = SQLITE_OPEN_NOMUTEX;
// After a checkpoint the WAL file is truncated back to at most this size.
constexpr std::int64_t kJournalSizeLimit = 64 << 20;

template <typename... Args>
void bind_all(Statement& statement, const Args&... args) {
  int index = 0;
  (statement.bind(++index, args), ...);
}

// Robot and map rows. Column lists are constants; values are always bound, never spliced.
constexpr std::string_view kRobotColumns =
    "id, name, urdf, content_hash, base_link, tip_link, overrides_json, created_unix_ms";
constexpr std::string_view kMapColumns =
    "id, robot_id, params_json, params_hash, status, sample_count, created_unix_ms, checksum";

template <typename... Args>
std::vector<RobotRecord> select_robots(Database& db, std::string_view operation,
                                       std::string_view clause, const Args&... args) {
  Statement statement(
      db, "SELECT " + std::string(kRobotColumns) + " FROM robots " + std::string(clause),
      operation);
  bind_all(statement, args...);
  std::vector<RobotRecord> robots;
  while (statement.step()) {
    robots.push_back({statement.column_int64(0), statement.column_text(1), statement.column_text(2),
                      statement.column_text(3), statement.column_text(4), statement.column_text(5),
                      statement.column_text(6), statement.column_int64(7)});
  }
  // Their other names: of the one robot, or all of them for several.
  if (robots.empty()) return robots;
  Statement names(db,
                  robots.size() == 1 ? "SELECT robot_id, name FROM robot_names WHERE robot_id = ?"
                                     : "SELECT robot_id, name FROM robot_names",
                  operation);
  if (robots.size() == 1) names.bind(1, robots.front().id);
  std::map<std::int64_t, std::vector<std::string>> by_robot;
  while (names.step()) by_robot[names.column_int64(0)].push_back(names.column_text(1));
  for (RobotRecord& robot : robots) {
    if (const auto it = by_robot.find(robot.id); it != by_robot.end()) {
      robot.other_names = std::move(it->second);
      std::sort(robot.other_names.begin(), robot.other_names.end());
    }
  }
  return robots;
}

template <typename... Args>
std::vector<MapRecord> select_maps(Database& db, std::string_view operation,
                                   std::string_view clause, const Args&... args) {
  Statement statement(
      db, "SELECT " + std::string(kMapColumns) + " FROM maps " + std::string(clause), operation);
  bind_all(statement, args...);
  std::vector<MapRecord> maps;
  while (statement.step()) {
    maps.push_back({statement.column_int64(0), statement.column_int64(1), statement.column_text(2),
                    statement.column_text(3), statement.column_text(4), statement.column_int64(5),
                    statement.column_int64(6), statement.column_text(7)});
  }
  return maps;
}

template <typename T>
std::optional<T> first(std::vector<T> rows) {
  if (rows.empty()) return std::nullopt;
  return std::move(rows.front());
}

void check_integrity(Database& db) {
  Statement statement(db, "PRAGMA integrity_check(10)", "open " + db.path() + ": integrity check");
  std::string problems;
  while (statement.step()) {
    const std::string line = statement.column_text(0);
    if (line == "ok") continue;
    if (!problems.empty()) problems += "; ";
    problems += line;
  }
  if (!problems.empty()) {
    throw SqliteError(SQLITE_CORRUPT,
                      "open " + db.path() + ": integrity check failed: " + problems);
  }
}

// SQLite stores a bound NaN as NULL; NULL reads back as NaN.
void bind_real(Statement& statement, int index, double value) {
  if (std::isnan(value)) {
    statement.bind_null(index);
  } else {
    statement.bind(index, value);
  }
}

double column_real(const Statement& statement, int column) {
  return statement.column_is_null(column) ? std::numeric_limits<double>::quiet_NaN()
                                          : statement.column_double(column);
}

void insert_figure_columns(Database& db, std::int64_t map_id,
                           const std::vector<FigureColumn>& columns) {
  if (columns.empty()) return;
  Statement insert(db,
                   "INSERT INTO map_figure_columns(map_id, name, sha256, data) VALUES(?, ?, ?, ?)",
                   "insert map figure column");
  for (const FigureColumn& column : columns) {
    bind_all(insert, map_id, column.name, sha256_hex(column.data));
    insert.bind_blob(4, column.data).run();
    insert.reset();
  }
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// Connections: one writer (mutex) and a pool of read-only readers.

struct SqliteStore::Impl {
  std::string path;
  SqliteStoreOptions options;
  bool in_memory = false;  // every connection to ":memory:" is a separate database

  std::mutex writer_mutex;
  std::optional<Database> writer;  // absent for a read-only store

  // Declared after the writer so readers close first and the writer's close checkpoints the WAL.
  std::mutex pool_mutex;
  std::condition_variable pool_changed;
  std::vector<Database> idle_readers;
  std::size_t reader_count = 0;  // idle plus lent out

  void open_read_write();
  void open_read_only();
  Database open_connection(int flags) const;
  Database acquire_reader();
  void release_reader(Database db);

  template <typename Body>
  static auto in_transaction(Database& db, Transaction::Mode mode, std::string_view operation,
                             Body& body) {
    Transaction transaction(db, mode, operation);
    if constexpr (std::is_void_v<decltype(body(db))>) {
      body(db);
      transaction.commit();
    } else {
      auto result = body(db);
      transaction.commit();
      return result;
    }
  }

  // Runs body(Database&) in a read transaction, i.e. on one consistent snapshot.
  template <typename Body>
  auto read(std::string_view operation, Body&& body) {
    if (in_memory) {
      std::lock_guard lock(writer_mutex);
      return in_transaction(*writer, Transaction::Mode::kDeferred, operation, body);
    }
    struct Lease {
      Impl& impl;
      Database db;
      ~Lease() { impl.release_reader(std::move(db)); }
    } lease{*this, acquire_reader()};
    return in_transaction(lease.db, Transaction::Mode::kDeferred, operation, body);
  }

  // Runs body(Database&) in a BEGIN IMMEDIATE transaction on the writer connection. A full,
  // read-only or failing file is named in the error, with the size limit when one is set.
  template <typename Body>
  auto write(std::string_view operation, Body&& body) {
    check_writable(operation);
    std::lock_guard lock(writer_mutex);
    try {
      return in_transaction(*writer, Transaction::Mode::kImmediate, operation, body);
    } catch (const StorageError& error) {
      rethrow_with_file(error);
    }
  }

  [[noreturn]] void rethrow_with_file(const StorageError& error) const {
    const ErrorKind kind = error.kind();
    if (kind != ErrorKind::kFull && kind != ErrorKind::kReadOnly && kind != ErrorKind::kIo) throw;
    std::string message = std::string(error.what()) + " (database " + path + ")";
    if (kind == ErrorKind::kFull && options.max_size_bytes > 0) {
      message += "; the database may not grow beyond " + std::to_string(options.max_size_bytes) +
                 " bytes (" + options.max_size_name + ")";
    }
    rethrow_with_message(error, message);
  }

  void check_writable(std::string_view operation) const {
    if (!writer) {
      throw SqliteError(SQLITE_READONLY, std::string(operation) + ": the database " + path +
                                             " is read-only (opened read-only)");
    }
  }

  void after_write(std::string_view step) const {
    if (options.test_after_write) options.test_after_write(step);
  }
};

Database SqliteStore::Impl::open_connection(int flags) const {
  Database db(path, flags | kConnectionFlags, options.statement_cache);
  db.set_busy_timeout(options.busy_timeout);
  return db;
}

void SqliteStore::Impl::open_read_write() {
  Database db =
      open_connection(SQLITE_OPEN_READWRITE | (options.create_if_missing ? SQLITE_OPEN_CREATE : 0));
  const std::string where = "open " + path;
  if (db.read_only()) {
    throw SqliteError(SQLITE_READONLY,
                      where + ": the file is not writable; open the store with read_only");
  }
  db.execute("PRAGMA foreign_keys = ON", where + ": enable foreign keys");

  // Refuse a too-new database before anything writes to the file (even switching to WAL does).
  schema::check_supported(db, schema::read_versions(db));
  if (options.check_integrity) check_integrity(db);

  const std::string mode = db.query_text("PRAGMA journal_mode = WAL", where + ": enable WAL");
  if (mode != "wal" && !(in_memory && mode == "memory")) {
    throw StorageError(ErrorKind::kIo,
                       where + ": cannot enable WAL (journal mode stays '" + mode + "')");
  }
  // FULL: a commit is on disk when put_* returns, even across power loss (see docs/storage.md).
  db.execute(
      "PRAGMA synchronous = FULL; PRAGMA journal_size_limit = " + std::to_string(kJournalSizeLimit),
      where + ": configure");
  schema::migrate(db);

  if (options.max_size_bytes > 0) {
    const std::int64_t page_size = std::stoll(db.query_text("PRAGMA page_size", where));
    const std::int64_t pages = std::max<std::int64_t>(1, options.max_size_bytes / page_size);
    db.execute("PRAGMA max_page_count = " + std::to_string(pages), where + ": limit size");
  }
  writer = std::move(db);
}

void SqliteStore::Impl::open_read_only() {
  const std::string where = "open " + path;
  if (in_memory) {
    throw StorageError(ErrorKind::kInvalidArgument,
                       where + ": an in-memory store cannot be read-only");
  }
  Database db = open_connection(SQLITE_OPEN_READONLY);
  std::optional<schema::Versions> versions;
  try {
    versions = schema::read_versions(db);
  } catch (const StorageError& error) {
    // A read-only reader of a WAL file still needs its -shm file (SQLITE_READONLY_CANTINIT).
    if (error.kind() != ErrorKind::kReadOnly || std::filesystem::exists(path + "-shm")) throw;
    rethrow_with_message(error,
                         where + ": cannot read it read-only: " + path +
                             "-shm does not exist and cannot be created (the directory is not "
                             "writable); SQLite needs it to read a WAL database (" +
                             error.what() + ")");
  }
  schema::check_current_for_read_only(where, versions);
  if (options.check_integrity) check_integrity(db);
  idle_readers.push_back(std::move(db));
  reader_count = 1;
}

Database SqliteStore::Impl::acquire_reader() {
  std::unique_lock lock(pool_mutex);
  pool_changed.wait(
      lock, [&] { return !idle_readers.empty() || reader_count < options.max_read_connections; });
  if (!idle_readers.empty()) {
    Database db = std::move(idle_readers.back());
    idle_readers.pop_back();
    return db;
  }
  ++reader_count;  // reserve a slot, then open outside the lock
  lock.unlock();
  try {
    return open_connection(SQLITE_OPEN_READONLY);
  } catch (...) {
    lock.lock();
    --reader_count;
    pool_changed.notify_one();
    throw;
  }
}

void SqliteStore::Impl::release_reader(Database db) {
  {
    std::lock_guard lock(pool_mutex);
    idle_readers.push_back(std::move(db));
  }
  pool_changed.notify_one();
}

// ---------------------------------------------------------------------------------------------
// SqliteStore

SqliteStore::SqliteStore(const std::string& path, SqliteStoreOptions options)
    : impl_(std::make_unique<Impl>()) {
  impl_->path = path;
  impl_->options = std::move(options);
  impl_->options.max_read_connections =
      std::max<std::size_t>(1, impl_->options.max_read_connections);
  impl_->in_memory = path.empty() || path == ":memory:";
  if (impl_->options.read_only) {
    impl_->open_read_only();
  } else {
    impl_->open_read_write();
  }
}

SqliteStore::~SqliteStore() = default;

int SqliteStore::schema_version() {
  return schema::kCurrentVersion;
}

const std::string& SqliteStore::path() const {
  return impl_->path;
}

RobotRecord SqliteStore::put_robot(const NewRobot& robot) {
  rules::validate(robot);
  const std::string hash = robot_content_hash(robot);
  // Same content stored already under this name: answered by a read, so it also works on a
  // read-only store.
  if (auto existing = find_robot_by_hash(hash); existing && rules::has_name(*existing, robot.name))
    return *existing;
  return impl_->write("put robot", [&](Database& db) {
    auto existing = first(select_robots(db, "put robot", "WHERE content_hash = ?", hash));
    if (existing && rules::has_name(*existing, robot.name)) return *existing;
    // Names are unique regardless of ASCII letter case (NOCASE folds A-Z only), across the
    // robots' names and their other names.
    if (auto clash = first(select_robots(db, "put robot",
                                         "WHERE name = ? COLLATE NOCASE OR id IN (SELECT robot_id "
                                         "FROM robot_names WHERE name = ? COLLATE NOCASE) "
                                         "ORDER BY id",
                                         robot.name, robot.name))) {
      rules::throw_name_clash(robot, *clash);
    }
    if (existing) {
      // Same content under a new name: one robot, which now also answers to it.
      Statement insert(db, "INSERT INTO robot_names(name, robot_id) VALUES(?, ?)",
                       "add robot name");
      bind_all(insert, robot.name, existing->id);
      insert.run();
      impl_->after_write("add robot name");
      return *first(select_robots(db, "put robot", "WHERE id = ?", existing->id));
    }
    RobotRecord record{0,
                       robot.name,
                       robot.urdf,
                       hash,
                       robot.base_link,
                       robot.tip_link,
                       robot.overrides_json,
                       now_unix_ms()};
    Statement insert(db,
                     "INSERT INTO robots(name, urdf, content_hash, base_link, tip_link, "
                     "overrides_json, created_unix_ms) VALUES(?, ?, ?, ?, ?, ?, ?)",
                     "insert robot");
    bind_all(insert, record.name, record.urdf, record.content_hash, record.base_link,
             record.tip_link, record.overrides_json, record.created_unix_ms);
    insert.run();
    record.id = db.last_insert_rowid();
    impl_->after_write("insert robot");
    return record;
  });
}

std::optional<RobotRecord> SqliteStore::get_robot(std::int64_t id) const {
  return impl_->read("get robot", [&](Database& db) {
    return first(select_robots(db, "get robot", "WHERE id = ?", id));
  });
}

std::optional<RobotRecord> SqliteStore::find_robot_by_name(std::string_view name) const {
  return impl_->read("find robot by name", [&](Database& db) {
    return first(select_robots(
        db, "find robot by name",
        "WHERE name = ? OR id IN (SELECT robot_id FROM robot_names WHERE name = ?) ORDER BY id",
        name, name));
  });
}

std::optional<RobotRecord> SqliteStore::find_robot_by_hash(std::string_view content_hash) const {
  return impl_->read("find robot by hash", [&](Database& db) {
    return first(select_robots(db, "find robot by hash", "WHERE content_hash = ?", content_hash));
  });
}

std::vector<RobotRecord> SqliteStore::list_robots() const {
  return impl_->read("list robots",
                     [&](Database& db) { return select_robots(db, "list robots", "ORDER BY id"); });
}

bool SqliteStore::delete_robot(std::int64_t id) {
  return impl_->write("delete robot", [&](Database& db) {
    Statement statement(db, "DELETE FROM robots WHERE id = ?", "delete robot");  // cascades
    statement.bind(1, id).run();
    const bool deleted = db.changes() > 0;
    impl_->after_write("delete robot");
    return deleted;
  });
}

MapRecord SqliteStore::put_map(const NewMap& map) {
  rules::validate(map);
  // Cheap path for a map that already exists; hashing megabytes is then unnecessary.
  if (auto existing = find_map(map.robot_id, map.params_hash)) return *existing;

  const std::vector<BlobDigest> digests = rules::digest_blobs(map.blobs);
  MapRecord record = rules::new_map_record(map, digests);

  return impl_->write("put map", [&](Database& db) {
    // Re-check under the lock: another writer may have stored the same map meanwhile.
    if (auto existing = first(select_maps(db, "put map", "WHERE robot_id = ? AND params_hash = ?",
                                          map.robot_id, map.params_hash))) {
      return *existing;
    }
    Statement robot(db, "SELECT 1 FROM robots WHERE id = ?", "put map");
    if (!robot.bind(1, map.robot_id).step()) {
      throw StorageError(ErrorKind::kNotFound,
                         "put map: robot " + std::to_string(map.robot_id) + " not found");
    }
    Statement insert_map(db,
                         "INSERT INTO maps(robot_id, params_json, params_hash, status, "
                         "sample_count, created_unix_ms, checksum) VALUES(?, ?, ?, ?, ?, ?, ?)",
                         "insert map");
    bind_all(insert_map, record.robot_id, record.params_json, record.params_hash, record.status,
             record.sample_count, record.created_unix_ms, record.checksum);
    insert_map.run();
    record.id = db.last_insert_rowid();
    impl_->after_write("insert map");

    Statement insert_blob(db,
                          "INSERT INTO map_blobs(map_id, kind, seq, sha256, data) "
                          "VALUES(?, ?, ?, ?, ?)",
                          "insert map blob");
    for (std::size_t i = 0; i < map.blobs.size(); ++i) {
      const Blob& blob = map.blobs[i];
      bind_all(insert_blob, record.id, blob.kind, blob.seq, digests[i].sha256);
      insert_blob.bind_blob(5, blob.data).run();
      insert_blob.reset();
      if (impl_->options.test_after_blob_insert) impl_->options.test_after_blob_insert(i + 1);
      impl_->after_write("insert map blob");
    }
    Statement insert_refined(db,
                             "INSERT INTO map_refined_extremes(map_id, cuboid, direction, figure, "
                             "sampled, sampled_sample, refined, q, reference_point_x, "
                             "reference_point_y, reference_point_z, improved, evaluations) "
                             "VALUES(?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                             "insert refined extreme");
    for (const RefinedExtremeRow& row : map.refined) {
      bind_all(insert_refined, record.id, row.cuboid, row.direction, row.figure);
      bind_real(insert_refined, 5, row.sampled);
      insert_refined.bind(6, row.sampled_sample);
      bind_real(insert_refined, 7, row.refined);
      const std::string q = rules::encode_doubles(row.q);  // bound without a copy: outlives run()
      insert_refined.bind_blob(8, q);
      for (int i = 0; i < 3; ++i) bind_real(insert_refined, 9 + i, row.reference_point_m[i]);
      insert_refined.bind(12, row.improved ? 1 : 0).bind(13, row.evaluations).run();
      insert_refined.reset();
    }
    if (!map.figures.empty()) {
      Statement insert_figures(db, "INSERT INTO map_figures(map_id, sha256, data) VALUES(?, ?, ?)",
                               "insert map figures");
      const std::string digest = sha256_hex(map.figures);
      bind_all(insert_figures, record.id, digest);
      insert_figures.bind_blob(3, map.figures).run();
    }
    insert_figure_columns(db, record.id, map.figure_columns);
    return record;  // visible to readers only once the transaction commits
  });
}

std::optional<MapRecord> SqliteStore::get_map(std::int64_t id) const {
  return impl_->read("get map", [&](Database& db) {
    return first(select_maps(db, "get map", "WHERE id = ?", id));
  });
}

std::optional<MapRecord> SqliteStore::find_map(std::int64_t robot_id,
                                               std::string_view params_hash) const {
  return impl_->read("find map", [&](Database& db) {
    return first(select_maps(db, "find map", "WHERE robot_id = ? AND params_hash = ?", robot_id,
                             params_hash));
  });
}

std::vector<MapRecord> SqliteStore::list_maps(std::optional<std::int64_t> robot_id) const {
  return impl_->read("list maps", [&](Database& db) {
    return robot_id ? select_maps(db, "list maps", "WHERE robot_id = ? ORDER BY id", *robot_id)
                    : select_maps(db, "list maps", "ORDER BY id");
  });
}

bool SqliteStore::delete_map(std::int64_t id) {
  return impl_->write("delete map", [&](Database& db) {
    Statement statement(db, "DELETE FROM maps WHERE id = ?", "delete map");  // cascades
    statement.bind(1, id).run();
    const bool deleted = db.changes() > 0;
    impl_->after_write("delete map");
    return deleted;
  });
}

std::vector<Blob> SqliteStore::read_blobs(std::int64_t map_id, std::string_view kind) const {
  struct Row {
    Blob blob;
    std::string sha256;
  };
  std::vector<Row> rows = impl_->read("read blobs", [&](Database& db) {
    Statement exists(db, "SELECT 1 FROM maps WHERE id = ?", "read blobs");
    if (!exists.bind(1, map_id).step()) {
      throw StorageError(ErrorKind::kNotFound,
                         "read blobs: map " + std::to_string(map_id) + " not found");
    }
    Statement select(db,
                     "SELECT seq, sha256, data FROM map_blobs WHERE map_id = ? AND kind = ? "
                     "ORDER BY seq",
                     "read blobs");
    bind_all(select, map_id, kind);
    std::vector<Row> found;
    while (select.step()) {
      found.push_back({{std::string(kind), select.column_int64(0), select.column_blob(2)},
                       select.column_text(1)});
    }
    return found;
  });

  // Verify after the read connection went back to the pool.
  std::vector<Blob> blobs;
  blobs.reserve(rows.size());
  for (Row& row : rows) {
    const std::string computed = sha256_hex(row.blob.data);
    if (computed != row.sha256) {
      rules::throw_blob_mismatch("read blobs: map " + std::to_string(map_id),
                                 {row.blob.kind, row.blob.seq, row.sha256}, computed);
    }
    blobs.push_back(std::move(row.blob));
  }
  return blobs;
}

std::vector<RefinedExtremeRow> SqliteStore::read_refined(std::int64_t map_id) const {
  constexpr std::string_view kOperation = "read refined extremes";
  return impl_->read(kOperation, [&](Database& db) {
    Statement exists(db, "SELECT 1 FROM maps WHERE id = ?", kOperation);
    if (!exists.bind(1, map_id).step()) {
      throw StorageError(ErrorKind::kNotFound, std::string(kOperation) + ": map " +
                                                   std::to_string(map_id) + " not found");
    }
    Statement select(db,
                     "SELECT cuboid, direction, figure, sampled, sampled_sample, refined, q, "
                     "reference_point_x, reference_point_y, reference_point_z, improved, "
                     "evaluations FROM map_refined_extremes WHERE map_id = ? "
                     "ORDER BY cuboid, direction, figure",
                     kOperation);
    select.bind(1, map_id);
    std::vector<RefinedExtremeRow> rows;
    while (select.step()) {
      RefinedExtremeRow row;
      row.cuboid = static_cast<std::int32_t>(select.column_int64(0));
      row.direction = static_cast<std::int32_t>(select.column_int64(1));
      row.figure = select.column_text(2);
      row.sampled = column_real(select, 3);
      row.sampled_sample = select.column_int64(4);
      row.refined = column_real(select, 5);
      row.q = rules::decode_doubles(select.column_blob(6), kOperation);
      for (int i = 0; i < 3; ++i) row.reference_point_m[i] = column_real(select, 7 + i);
      row.improved = select.column_int64(10) != 0;
      row.evaluations = select.column_int64(11);
      rows.push_back(std::move(row));
    }
    return rows;
  });
}

std::optional<std::string> SqliteStore::read_figures(std::int64_t map_id) const {
  constexpr std::string_view kOperation = "read map figures";
  struct Row {
    std::string sha256, data;
  };
  const std::optional<Row> row = impl_->read(kOperation, [&](Database& db) {
    Statement exists(db, "SELECT 1 FROM maps WHERE id = ?", kOperation);
    if (!exists.bind(1, map_id).step()) {
      throw StorageError(ErrorKind::kNotFound, std::string(kOperation) + ": map " +
                                                   std::to_string(map_id) + " not found");
    }
    Statement select(db, "SELECT sha256, data FROM map_figures WHERE map_id = ?", kOperation);
    select.bind(1, map_id);
    if (!select.step()) return std::optional<Row>();
    return std::optional<Row>(Row{select.column_text(0), select.column_blob(1)});
  });
  // Verified after the read connection went back to the pool.
  if (!row) return std::nullopt;
  rules::check_figures_digest(map_id, row->sha256, row->data);
  return row->data;
}

std::vector<FigureColumn> SqliteStore::read_figure_columns(
    std::int64_t map_id, const std::vector<std::string>& names) const {
  constexpr std::string_view kOperation = "read map figures";
  struct Row {
    FigureColumn column;
    std::string sha256;
  };
  std::vector<Row> rows = impl_->read(kOperation, [&](Database& db) {
    Statement exists(db, "SELECT 1 FROM maps WHERE id = ?", kOperation);
    if (!exists.bind(1, map_id).step()) {
      throw StorageError(ErrorKind::kNotFound, std::string(kOperation) + ": map " +
                                                   std::to_string(map_id) + " not found");
    }
    std::vector<Row> found;
    if (names.empty()) {
      Statement all(db,
                    "SELECT name, sha256, data FROM map_figure_columns WHERE map_id = ? "
                    "ORDER BY name",
                    kOperation);
      all.bind(1, map_id);
      while (all.step())
        found.push_back({{all.column_text(0), all.column_blob(2)}, all.column_text(1)});
      return found;
    }
    Statement one(db, "SELECT sha256, data FROM map_figure_columns WHERE map_id = ? AND name = ?",
                  kOperation);
    for (const std::string& name : names) {
      bind_all(one, map_id, name);
      if (one.step()) found.push_back({{name, one.column_blob(1)}, one.column_text(0)});
      one.reset();
    }
    return found;
  });
  // Verified after the read connection went back to the pool.
  std::vector<FigureColumn> columns;
  columns.reserve(rows.size());
  for (Row& row : rows) {
    rules::check_figure_column_digest(map_id, row.column.name, row.sha256, row.column.data);
    columns.push_back(std::move(row.column));
  }
  return columns;
}

bool SqliteStore::add_figure_columns(std::int64_t map_id,
                                     const std::vector<FigureColumn>& columns) {
  constexpr std::string_view kOperation = "add map figure columns";
  rules::validate(kOperation, columns);
  return impl_->write(kOperation, [&](Database& db) {
    Statement exists(db, "SELECT 1 FROM maps WHERE id = ?", kOperation);
    if (!exists.bind(1, map_id).step()) return false;
    Statement has(db, "SELECT 1 FROM map_figure_columns WHERE map_id = ? LIMIT 1", kOperation);
    if (has.bind(1, map_id).step()) return false;
    insert_figure_columns(db, map_id, columns);
    impl_->after_write(kOperation);
    return true;
  });
}

void SqliteStore::verify_map(std::int64_t map_id) const {
  impl_->read("verify map", [&](Database& db) {
    const std::string where = "verify map: map " + std::to_string(map_id);
    const auto map = first(select_maps(db, "verify map", "WHERE id = ?", map_id));
    if (!map) throw StorageError(ErrorKind::kNotFound, where + " not found");
    // One blob in memory at a time.
    Statement select(db, "SELECT kind, seq, sha256, data FROM map_blobs WHERE map_id = ?",
                     "verify map");
    select.bind(1, map_id);
    std::vector<BlobDigest> digests;
    while (select.step()) {
      BlobDigest digest{select.column_text(0), select.column_int64(1), select.column_text(2)};
      const std::string computed = sha256_hex(select.column_blob(3));
      if (computed != digest.sha256) rules::throw_blob_mismatch(where, digest, computed);
      digests.push_back(std::move(digest));
    }
    rules::check_map_checksum(where, *map, std::move(digests));
  });
}

void SqliteStore::check_writable(std::string_view operation) const {
  impl_->check_writable(operation);
}

}  // namespace safetymap::storage
