#include "storage/postgres/postgres_store.hpp"

#include <spdlog/spdlog.h>

#include <poll.h>

#include <algorithm>
#include <atomic>
#include <condition_variable>
#include <cstdio>
#include <map>
#include <mutex>
#include <optional>
#include <sstream>
#include <thread>
#include <type_traits>
#include <utility>
#include <vector>

#include "storage/postgres/connection.hpp"
#include "storage/postgres/migrations.hpp"
#include "storage/store_rules.hpp"
#include "util/sha256.hpp"

namespace safetymap::storage {
namespace {

using Clock = std::chrono::steady_clock;
using pg::Connection;
using pg::Params;
using pg::Result;

// The key of the write lock (pg_advisory_xact_lock): an arbitrary constant, the same in every
// replica ("SMAP" "WRIT"; the migration lock is storage/postgres/migrations.cpp's).
constexpr std::int64_t kWriteLockKey = 0x534d415057524954;
// Build claims use the two-key form pg_try_advisory_lock(int4, int4), a separate key space from
// the int8 locks above: ("SMAP" as int4, a hash of robot and parameters).
constexpr std::int32_t kBuildClaimClass = 0x534d4150;

using pg::kReadMode;
using pg::kWriteMode;

// ---------------------------------------------------------------------------------------------
// Rows. Column lists are constants; values are always parameters.

constexpr std::string_view kRobotColumns =
    "id, name, urdf, content_hash, base_link, tip_link, overrides_json, created_unix_ms";
constexpr std::string_view kMapColumns =
    "id, robot_id, params_json, params_hash, status, sample_count, created_unix_ms, checksum";
// Names compare regardless of ASCII letter case only, as SQLite's NOCASE does.
constexpr std::string_view kFoldAscii =
    "'ABCDEFGHIJKLMNOPQRSTUVWXYZ', 'abcdefghijklmnopqrstuvwxyz'";

std::vector<RobotRecord> select_robots(Connection& db, std::string_view operation,
                                       std::string_view clause, const Params& params = {}) {
  const Result rows =
      db.query("SELECT " + std::string(kRobotColumns) + " FROM robots " + std::string(clause),
               params, operation);
  std::vector<RobotRecord> robots;
  for (int r = 0; r < rows.rows(); ++r) {
    robots.push_back({rows.int64(r, 0), rows.bytes(r, 1), rows.bytes(r, 2), rows.bytes(r, 3),
                      rows.bytes(r, 4), rows.bytes(r, 5), rows.bytes(r, 6), rows.int64(r, 7)});
  }
  // Their other names: of the one robot, or all of them for several.
  if (robots.empty()) return robots;
  const Result names = robots.size() == 1
                           ? db.query("SELECT robot_id, name FROM robot_names WHERE robot_id = $1",
                                      Params().add(robots.front().id), operation)
                           : db.query("SELECT robot_id, name FROM robot_names", operation);
  std::map<std::int64_t, std::vector<std::string>> by_robot;
  for (int r = 0; r < names.rows(); ++r) {
    by_robot[names.int64(r, 0)].push_back(names.bytes(r, 1));
  }
  for (RobotRecord& robot : robots) {
    if (const auto it = by_robot.find(robot.id); it != by_robot.end()) {
      robot.other_names = std::move(it->second);
      std::sort(robot.other_names.begin(), robot.other_names.end());
    }
  }
  return robots;
}

std::vector<MapRecord> select_maps(Connection& db, std::string_view operation,
                                   std::string_view clause, const Params& params = {}) {
  const Result rows =
      db.query("SELECT " + std::string(kMapColumns) + " FROM maps " + std::string(clause), params,
               operation);
  std::vector<MapRecord> maps;
  for (int r = 0; r < rows.rows(); ++r) {
    maps.push_back({rows.int64(r, 0), rows.int64(r, 1), rows.bytes(r, 2), rows.bytes(r, 3),
                    rows.bytes(r, 4), rows.int64(r, 5), rows.int64(r, 6), rows.bytes(r, 7)});
  }
  return maps;
}

void insert_figure_columns(Connection& db, std::int64_t map_id,
                           const std::vector<FigureColumn>& columns) {
  for (const FigureColumn& column : columns) {
    db.query(
        "INSERT INTO map_figure_columns(map_id, name, sha256, data) VALUES($1, $2, $3, $4)",
        Params().add(map_id).add(column.name).add(sha256_hex(column.data)).add_bytea(column.data),
        "insert map figure column");
  }
}

template <typename T>
std::optional<T> first(std::vector<T> rows) {
  if (rows.empty()) return std::nullopt;
  return std::move(rows.front());
}

void require_map(Connection& db, std::string_view operation, std::int64_t map_id) {
  if (db.query("SELECT 1 FROM maps WHERE id = $1", Params().add(map_id), operation).rows() == 0) {
    throw StorageError(ErrorKind::kNotFound,
                       std::string(operation) + ": map " + std::to_string(map_id) + " not found");
  }
}

std::string_view kind_name(StoreChange::Kind kind) {
  switch (kind) {
    case StoreChange::Kind::kRobotStored:
      return "robot_stored";
    case StoreChange::Kind::kRobotDeleted:
      return "robot_deleted";
    case StoreChange::Kind::kMapStored:
      return "map_stored";
    case StoreChange::Kind::kMapDeleted:
      return "map_deleted";
    case StoreChange::Kind::kMissed:
    case StoreChange::Kind::kLost:
      break;
  }
  return "missed";
}

// Queued with the transaction: delivered to listeners only if it commits.
void notify(Connection& db, const StoreChange& change) {
  db.query("SELECT pg_notify($1, $2)",
           Params()
               .add(PostgresStore::kChangeChannel)
               .add(std::string(kind_name(change.kind)) + " " + std::to_string(change.robot_id) +
                    " " + std::to_string(change.map_id)),
           "notify replicas");
}

// A payload of notify(); nullopt for anything else (another program on the channel).
std::optional<StoreChange> parse_change(const std::string& payload) {
  std::istringstream words(payload);
  std::string kind;
  StoreChange change;
  if (!(words >> kind >> change.robot_id >> change.map_id)) return std::nullopt;
  for (const auto candidate : {StoreChange::Kind::kRobotStored, StoreChange::Kind::kRobotDeleted,
                               StoreChange::Kind::kMapStored, StoreChange::Kind::kMapDeleted}) {
    if (kind == kind_name(candidate)) {
      change.kind = candidate;
      return change;
    }
  }
  return std::nullopt;
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// The connection pool.

struct PostgresStore::Impl {
  pg::ConnectionTarget target;
  PostgresStoreOptions options;
  std::string description;
  bool created_schema = false;

  std::mutex pool_mutex;
  std::condition_variable pool_changed;
  std::vector<Connection> idle;
  std::size_t connection_count = 0;  // idle plus lent out

  Connection open_connection() const {
    Connection connection(target);
    std::string setup = "SET lock_timeout = " + std::to_string(options.busy_timeout.count());
    if (options.read_only) setup += "; SET default_transaction_read_only = on";
    connection.execute(setup, "configure the session of " + connection.description());
    return connection;
  }

  // A pooled connection, or a new one; waits for a free slot until the thread's deadline.
  Connection acquire(std::string_view operation) {
    std::unique_lock lock(pool_mutex);
    const auto free = [&] { return !idle.empty() || connection_count < options.max_connections; };
    const auto deadline = DatabaseDeadline::current().value_or(Clock::now() + options.timeout);
    if (!pool_changed.wait_until(lock, deadline, free)) {
      throw StorageError(ErrorKind::kIo,
                         std::string(operation) + ": all " +
                             std::to_string(options.max_connections) + " connections to " +
                             description +
                             " stayed busy until the call's deadline (is the database stalled?)");
    }
    if (!idle.empty()) {
      Connection connection = std::move(idle.back());
      idle.pop_back();
      return connection;
    }
    ++connection_count;  // reserve a slot, then connect outside the lock
    lock.unlock();
    try {
      try {
        return open_connection();
      } catch (const pg::Stalled& stalled) {
        throw pg::Stalled(std::string(operation) + ": " + stalled.what(), stalled.silence());
      }
    } catch (...) {
      lock.lock();
      --connection_count;
      pool_changed.notify_one();
      throw;
    }
  }

  // Keeps a healthy connection for the next caller; drops a lost one.
  void release(Connection connection) {
    {
      std::lock_guard lock(pool_mutex);
      if (connection.healthy()) {
        idle.push_back(std::move(connection));
      } else {
        --connection_count;
      }
    }
    pool_changed.notify_one();
  }

  struct Lease {
    Impl& impl;
    std::optional<Connection> connection;
    Lease(Impl& owner, std::string_view operation)
        : impl(owner), connection(owner.acquire(operation)) {}
    ~Lease() { impl.release(std::move(*connection)); }
    Connection& operator*() { return *connection; }
  };

  template <typename Body>
  static auto in_transaction(Connection& db, std::string_view mode, std::string_view operation,
                             Body&& body) {
    pg::Transaction transaction(db, mode, operation);
    if constexpr (std::is_void_v<decltype(body(db))>) {
      body(db);
      transaction.commit();
    } else {
      auto result = body(db);
      transaction.commit();
      return result;
    }
  }

  // Runs body(Connection&) on one snapshot; retried once on a new connection when the pooled
  // one turns out to be lost (e.g. the server restarted since it was last used).
  template <typename Body>
  auto read(std::string_view operation, Body&& body) {
    const Bounded bounded(*this, operation);
    for (int attempt = 0;; ++attempt) {
      try {
        Lease lease(*this, operation);
        try {
          return bounded.answered(
              [&] { return in_transaction(*lease, kReadMode, operation, body); });
        } catch (const pg::Stalled&) {
          throw;
        } catch (const StorageError& error) {
          if (attempt > 0 || error.kind() != ErrorKind::kIo || (*lease).healthy()) throw;
        }
      } catch (const pg::Stalled& stalled) {
        bounded.stalled(stalled);
      } catch (const StorageError& error) {
        bounded.answered_with(error);
      }
    }
  }

  // Runs body(Connection&) in a write transaction under the write lock of the database. A pooled
  // connection found lost at BEGIN (nothing was written) is replaced once; a write cut off later
  // fails with kIo, as it may or may not have committed.
  template <typename Body>
  auto write(std::string_view operation, Body&& body) {
    check_writable(operation);
    const Bounded bounded(*this, operation);
    for (int attempt = 0;; ++attempt) {
      try {
        Lease lease(*this, operation);
        bool begun = false;
        try {
          return bounded.answered([&] {
            return in_transaction(*lease, kWriteMode, operation, [&](Connection& db) {
              begun = true;
              db.query("SELECT pg_advisory_xact_lock($1)", Params().add(kWriteLockKey),
                       std::string(operation) + ": wait for the write lock");
              return body(db);
            });
          });
        } catch (const pg::Stalled&) {
          throw;
        } catch (const StorageError& error) {
          const bool lost_at_begin =
              !begun && error.kind() == ErrorKind::kIo && !(*lease).healthy();
          if (attempt > 0 || !lost_at_begin) rethrow_naming_database(error);
        }
      } catch (const pg::Stalled& stalled) {
        bounded.stalled(stalled);
      } catch (const StorageError& error) {
        bounded.answered_with(error);
      }
    }
  }

  // What one read or write tells of the database's answering. Its waits are bounded by the
  // thread's deadline, else each by options.timeout (a large write may take many statements).
  class Bounded {
   public:
    Bounded(Impl& impl, std::string_view operation)
        : impl_(impl), operation_(operation), started_(Clock::now()) {}

    // run()'s result, noting the answer.
    template <typename Run>
    auto answered(Run&& run) const {
      if constexpr (std::is_void_v<decltype(run())>) {
        run();
        impl_.answered_since(started_);
      } else {
        auto result = run();
        impl_.answered_since(started_);
        return result;
      }
    }
    [[noreturn]] void stalled(const pg::Stalled& error) const {
      impl_.noticed_stall(operation_, error.silence());
      throw;
    }
    // An error the server sent (not a lost connection) is an answer too; rethrown.
    [[noreturn]] void answered_with(const StorageError& error) const {
      if (error.kind() != ErrorKind::kIo) impl_.answered_since(started_);
      throw;
    }

   private:
    Impl& impl_;
    std::string_view operation_;
    Clock::time_point started_;
  };

  // Stalls: reported once when an operation gets no answer in time, and once when an operation
  // begun after that gets one.
  std::atomic<bool> stalled{false};
  std::mutex stall_mutex;
  Clock::time_point stall_noticed{};
  Clock::time_point stall_began{};

  void noticed_stall(std::string_view operation, std::chrono::milliseconds silence) {
    {
      std::lock_guard lock(stall_mutex);
      if (stalled) return;
      stalled = true;
      stall_noticed = Clock::now();
      stall_began = stall_noticed - silence;
    }
    if (options.on_stall) options.on_stall({true, description, std::string(operation), silence});
  }

  void answered_since(Clock::time_point started) {
    if (!stalled.load(std::memory_order_relaxed)) return;
    std::chrono::milliseconds lasted{};
    {
      std::lock_guard lock(stall_mutex);
      if (!stalled || started < stall_noticed) return;  // asked before the stall was noticed
      stalled = false;
      lasted = std::chrono::duration_cast<std::chrono::milliseconds>(Clock::now() - stall_began);
    }
    if (options.on_stall) options.on_stall({false, description, "", lasted});
  }

  [[noreturn]] void rethrow_naming_database(const StorageError& error) const {
    const ErrorKind kind = error.kind();
    const std::string message = error.what();
    if ((kind != ErrorKind::kFull && kind != ErrorKind::kReadOnly && kind != ErrorKind::kIo &&
         kind != ErrorKind::kBusy) ||
        message.find(description) != std::string::npos) {
      throw;
    }
    throw StorageError(kind, message + " (database " + description + ")");
  }

  void check_writable(std::string_view operation) const {
    if (options.read_only) {
      throw StorageError(ErrorKind::kReadOnly, std::string(operation) + ": the database " +
                                                   description +
                                                   " is read-only (opened read-only)");
    }
  }

  void after_write(std::string_view step) const {
    if (options.test_after_write) options.test_after_write(step);
  }

  // The change listener (watch_changes).
  std::mutex watch_mutex;
  std::condition_variable watch_wakeup;
  bool stop_watching = false;
  std::function<void(const StoreChange&)> on_change;
  std::thread watcher;

  void stop_watcher() {
    {
      std::lock_guard lock(watch_mutex);
      stop_watching = true;
    }
    watch_wakeup.notify_all();
    if (watcher.joinable()) watcher.join();
  }

  bool stopping() {
    std::lock_guard lock(watch_mutex);
    return stop_watching;
  }

  // Reports every notification on `listening`; when it is lost, LISTENs on a new connection,
  // reconnecting with backoff.
  // A connection LISTENing on the channel; kMissed is reported once it listens.
  Connection listen() {
    Connection connection(target);
    connection.execute("LISTEN " + std::string(PostgresStore::kChangeChannel),
                       "listen for changes");
    on_change(StoreChange{});
    return connection;
  }

  void watch_loop(std::optional<Connection> listening) {
    std::chrono::milliseconds backoff(100);
    bool lost = !listening;  // kLost is reported once per outage
    if (lost) on_change(StoreChange{StoreChange::Kind::kLost});
    while (!stopping()) {
      try {
        Connection connection = listening ? std::move(*listening) : listen();
        listening.reset();
        lost = false;
        backoff = std::chrono::milliseconds(100);
        while (!stopping()) {
          pollfd socket{PQsocket(connection.handle()), POLLIN, 0};
          ::poll(&socket, 1, 100);  // wakes up to check stopping() at least every 0.1 s
          if (PQconsumeInput(connection.handle()) == 0 ||
              PQstatus(connection.handle()) != CONNECTION_OK) {
            throw StorageError(ErrorKind::kIo,
                               "the change listener lost its connection to " + description);
          }
          while (PGnotify* notification = PQnotifies(connection.handle())) {
            const std::optional<StoreChange> change = parse_change(notification->extra);
            PQfreemem(notification);
            if (change) on_change(*change);
          }
        }
      } catch (const std::exception& error) {
        spdlog::warn("{}; reconnecting in {} ms", error.what(), backoff.count());
        if (!lost) {
          lost = true;
          on_change(StoreChange{StoreChange::Kind::kLost});
        }
        std::unique_lock lock(watch_mutex);
        watch_wakeup.wait_for(lock, backoff, [&] { return stop_watching; });
        backoff = std::min(backoff * 2, std::chrono::milliseconds(5000));
      }
    }
  }
};

// ---------------------------------------------------------------------------------------------
// PostgresStore

PostgresStore::PostgresStore(const std::string& dsn, PostgresStoreOptions options)
    : impl_(std::make_unique<Impl>()) {
  impl_->target = {dsn, std::move(options.password), options.timeout, options.statement_cache};
  options.password.clear();
  impl_->options = std::move(options);
  impl_->options.max_connections = std::max<std::size_t>(1, impl_->options.max_connections);

  // Connecting waits at most pg::kConnectTimeout; the schema's statements get an hour (a large
  // migration), more than any call's bound.
  const DatabaseDeadline opening(Clock::now() + std::chrono::hours(1));
  Connection first = impl_->open_connection();
  impl_->description = first.description();
  const std::string where = "open " + impl_->description;
  if (impl_->options.read_only) {
    std::optional<schema::Versions> versions;
    {
      pg::Transaction transaction(first, kReadMode, "read schema");
      versions = schema::read_versions(first, where);
      transaction.commit();
    }
    schema::check_current_for_read_only(where, versions);
  } else {
    impl_->created_schema = schema::migrate(first, where) == 0;
  }
  impl_->idle.push_back(std::move(first));
  impl_->connection_count = 1;
}

PostgresStore::~PostgresStore() {
  impl_->stop_watcher();
}

namespace {

// A build claim's holder shows its progress to the waiting replicas as the application_name
// of the claim's session (visible to every role in pg_stat_activity; gone with the session):
// "safetymap build <phase> <fraction>".
constexpr std::string_view kBuildProgressPrefix = "safetymap build ";

void set_application_name(Connection& connection, const std::string& name) {
  connection.query("SELECT set_config('application_name', $1, false)", Params().add(name),
                   "publish build progress");
}

class PostgresBuildClaim final : public BuildClaim {
 public:
  PostgresBuildClaim(Connection connection, std::int32_t key)
      : connection_(std::move(connection)), key_(key) {}
  ~PostgresBuildClaim() override {
    try {
      connection_.query("SELECT pg_advisory_unlock($1::int4, $2::int4)",
                        Params().add(kBuildClaimClass).add(key_), "release a build claim");
    } catch (const StorageError&) {
      // The connection is closed below either way, which releases the lock.
    }
  }

  // At most every 100 ms, and at every change of phase (builds report from several threads).
  void publish_progress(std::string_view phase, double fraction) override {
    std::lock_guard lock(mutex_);
    const auto now = std::chrono::steady_clock::now();
    if (phase == phase_ && now - published_ < std::chrono::milliseconds(100)) return;
    phase_ = std::string(phase);
    published_ = now;
    char text[32];
    std::snprintf(text, sizeof text, "%.4f", std::clamp(fraction, 0.0, 1.0));
    try {
      set_application_name(connection_, std::string(kBuildProgressPrefix) + phase_ + " " + text);
    } catch (const StorageError&) {
      // Best effort: a waiter then sees no progress, and the build goes on.
    }
  }

 private:
  Connection connection_;
  std::int32_t key_;
  std::mutex mutex_;
  std::string phase_;
  std::chrono::steady_clock::time_point published_{};
};

// FNV-1a over "robot_id/params_hash", folded to 32 bits: a collision only serialises two
// different builds.
std::int32_t build_claim_key(std::int64_t robot_id, std::string_view params_hash) {
  std::uint64_t h = 1469598103934665603ULL;
  for (const char c : std::to_string(robot_id) + "/" + std::string(params_hash)) {
    h = (h ^ static_cast<unsigned char>(c)) * 1099511628211ULL;
  }
  return static_cast<std::int32_t>(static_cast<std::uint32_t>(h ^ (h >> 32)));
}

// "<phase> <fraction>" from a holder's application_name; nullopt for anything else.
std::optional<std::pair<std::string, double>> parse_build_progress(const std::string& name) {
  if (!name.starts_with(kBuildProgressPrefix)) return std::nullopt;
  std::istringstream words(name.substr(kBuildProgressPrefix.size()));
  std::string phase;
  double fraction = 0;
  if (!(words >> phase >> fraction)) return std::nullopt;
  return std::pair{phase, fraction};
}

// An id list as a PostgreSQL array literal, for "= ANY($1::bigint[])".
std::string id_array(const std::vector<std::int64_t>& ids) {
  std::string text = "{";
  for (std::size_t i = 0; i < ids.size(); ++i) text += (i ? "," : "") + std::to_string(ids[i]);
  return text + "}";
}

// The ids of `ids` that `table` still has, in the order given.
std::vector<std::int64_t> existing_ids(Connection& db, std::string_view table,
                                       const std::vector<std::int64_t>& ids) {
  const Result rows =
      db.query("SELECT id FROM " + std::string(table) + " WHERE id = ANY($1::bigint[])",
               Params().add(id_array(ids)), "check cached " + std::string(table));
  std::vector<std::int64_t> stored;
  for (int r = 0; r < rows.rows(); ++r) stored.push_back(rows.int64(r, 0));
  std::vector<std::int64_t> found;
  for (const std::int64_t id : ids) {
    if (std::find(stored.begin(), stored.end(), id) != stored.end()) found.push_back(id);
  }
  return found;
}

}  // namespace

std::unique_ptr<BuildClaim> PostgresStore::claim_build(std::int64_t robot_id,
                                                       std::string_view params_hash,
                                                       const std::function<bool()>& cancelled,
                                                       const BuilderProgress& builder_progress) {
  const std::int32_t key = build_claim_key(robot_id, params_hash);
  Connection connection = impl_->open_connection();
  // The holder's session, found through its granted lock (pg_locks shows the two int4 keys as
  // classid and objid, objsubid 2).
  const std::string query =
      "SELECT pg_try_advisory_lock($1::int4, $2::int4), (SELECT a.application_name FROM "
      "pg_locks l JOIN pg_stat_activity a ON a.pid = l.pid WHERE l.locktype = 'advisory' AND "
      "l.granted AND l.objsubid = 2 AND l.classid = $3::bigint::oid AND l.objid = $4::bigint::oid "
      "AND l.database = (SELECT oid FROM pg_database WHERE datname = current_database()) "
      "AND l.pid <> pg_backend_pid() LIMIT 1)";
  std::string shown;  // the holder's progress last passed on
  while (true) {
    const Result got =
        connection.query(query,
                         Params()
                             .add(kBuildClaimClass)
                             .add(key)
                             .add(std::int64_t{static_cast<std::uint32_t>(kBuildClaimClass)})
                             .add(std::int64_t{static_cast<std::uint32_t>(key)}),
                         "claim the build of a map on " + impl_->description);
    if (got.boolean(0, 0)) {
      set_application_name(connection, std::string(kBuildProgressPrefix) + "sampling 0");
      return std::make_unique<PostgresBuildClaim>(std::move(connection), key);
    }
    if (cancelled && cancelled()) return nullptr;
    if (builder_progress && !got.is_null(0, 1) && got.bytes(0, 1) != shown) {
      shown = got.bytes(0, 1);
      if (const auto progress = parse_build_progress(shown)) {
        builder_progress(progress->first, progress->second);
      }
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
}

std::vector<std::int64_t> PostgresStore::existing_robots(
    const std::vector<std::int64_t>& ids) const {
  return impl_->read("check cached robots",
                     [&](Connection& db) { return existing_ids(db, "robots", ids); });
}

std::vector<std::int64_t> PostgresStore::existing_maps(const std::vector<std::int64_t>& ids) const {
  return impl_->read("check cached maps",
                     [&](Connection& db) { return existing_ids(db, "maps", ids); });
}

void PostgresStore::watch_changes(std::function<void(const StoreChange&)> on_change) {
  impl_->stop_watcher();
  if (!on_change) return;
  impl_->stop_watching = false;  // the watcher thread is joined: no other access
  impl_->on_change = std::move(on_change);
  // The first LISTEN (and its kMissed) before returning, so that the caller knows from here on
  // every change; if the database cannot be reached now, the thread keeps trying.
  std::optional<Connection> listening;
  try {
    listening = impl_->listen();
  } catch (const StorageError& error) {
    spdlog::warn("{}; listening for changes from a thread", error.what());
  }
  impl_->watcher = std::thread([impl = impl_.get(), first = std::move(listening)]() mutable {
    impl->watch_loop(std::move(first));
  });
}

const std::string& PostgresStore::description() const {
  return impl_->description;
}

bool PostgresStore::created_schema() const {
  return impl_->created_schema;
}

RobotRecord PostgresStore::put_robot(const NewRobot& robot) {
  rules::validate(robot);
  const std::string hash = robot_content_hash(robot);
  // Same content stored already under this name: answered by a read, so it also works on a
  // read-only store.
  if (auto existing = find_robot_by_hash(hash); existing && rules::has_name(*existing, robot.name))
    return *existing;
  return impl_->write("put robot", [&](Connection& db) {
    auto existing =
        first(select_robots(db, "put robot", "WHERE content_hash = $1", Params().add(hash)));
    if (existing && rules::has_name(*existing, robot.name)) return *existing;
    // Names are unique regardless of ASCII letter case, across the robots' names and their
    // other names.
    const std::string folded_name = "translate(name, " + std::string(kFoldAscii) + ")";
    const std::string folded_param = "translate($1, " + std::string(kFoldAscii) + ")";
    if (auto clash = first(select_robots(db, "put robot",
                                         "WHERE " + folded_name + " = " + folded_param +
                                             " OR id IN (SELECT robot_id FROM robot_names WHERE " +
                                             folded_name + " = " + folded_param + ") ORDER BY id",
                                         Params().add(robot.name)))) {
      rules::throw_name_clash(robot, *clash);
    }
    if (existing) {
      // Same content under a new name: one robot, which now also answers to it.
      db.query("INSERT INTO robot_names(name, robot_id) VALUES($1, $2)",
               Params().add(robot.name).add(existing->id), "add robot name");
      impl_->after_write("add robot name");
      notify(db, {StoreChange::Kind::kRobotStored, existing->id, 0});
      return *first(select_robots(db, "put robot", "WHERE id = $1", Params().add(existing->id)));
    }
    RobotRecord record{0,
                       robot.name,
                       robot.urdf,
                       hash,
                       robot.base_link,
                       robot.tip_link,
                       robot.overrides_json,
                       rules::now_unix_ms()};
    const Result inserted = db.query(
        "INSERT INTO robots(name, urdf, content_hash, base_link, tip_link, overrides_json, "
        "created_unix_ms) VALUES($1, $2, $3, $4, $5, $6, $7) RETURNING id",
        Params()
            .add(record.name)
            .add(record.urdf)
            .add(record.content_hash)
            .add(record.base_link)
            .add(record.tip_link)
            .add(record.overrides_json)
            .add(record.created_unix_ms),
        "insert robot");
    record.id = inserted.int64(0, 0);
    impl_->after_write("insert robot");
    notify(db, {StoreChange::Kind::kRobotStored, record.id, 0});
    return record;
  });
}

std::optional<RobotRecord> PostgresStore::get_robot(std::int64_t id) const {
  return impl_->read("get robot", [&](Connection& db) {
    return first(select_robots(db, "get robot", "WHERE id = $1", Params().add(id)));
  });
}

std::optional<RobotRecord> PostgresStore::find_robot_by_name(std::string_view name) const {
  return impl_->read("find robot by name", [&](Connection& db) {
    return first(select_robots(db, "find robot by name",
                               "WHERE name = $1 OR id IN (SELECT robot_id FROM robot_names WHERE "
                               "name = $1) ORDER BY id",
                               Params().add(name)));
  });
}

std::optional<RobotRecord> PostgresStore::find_robot_by_hash(std::string_view content_hash) const {
  return impl_->read("find robot by hash", [&](Connection& db) {
    return first(select_robots(db, "find robot by hash", "WHERE content_hash = $1",
                               Params().add(content_hash)));
  });
}

std::vector<RobotRecord> PostgresStore::list_robots() const {
  return impl_->read("list robots", [&](Connection& db) {
    return select_robots(db, "list robots", "ORDER BY id");
  });
}

bool PostgresStore::delete_robot(std::int64_t id) {
  return impl_->write("delete robot", [&](Connection& db) {
    const bool deleted = db.query("DELETE FROM robots WHERE id = $1", Params().add(id),
                                  "delete robot")  // cascades
                             .changed_rows() > 0;
    impl_->after_write("delete robot");
    if (deleted) notify(db, {StoreChange::Kind::kRobotDeleted, id, 0});
    return deleted;
  });
}

MapRecord PostgresStore::put_map(const NewMap& map) {
  rules::validate(map);
  // Cheap path for a map that already exists; hashing megabytes is then unnecessary.
  if (auto existing = find_map(map.robot_id, map.params_hash)) return *existing;

  const std::vector<BlobDigest> digests = rules::digest_blobs(map.blobs);
  MapRecord record = rules::new_map_record(map, digests);

  return impl_->write("put map", [&](Connection& db) {
    // Re-check under the lock: another writer may have stored the same map meanwhile.
    if (auto existing = first(select_maps(db, "put map", "WHERE robot_id = $1 AND params_hash = $2",
                                          Params().add(map.robot_id).add(map.params_hash)))) {
      return *existing;
    }
    if (db.query("SELECT 1 FROM robots WHERE id = $1", Params().add(map.robot_id), "put map")
            .rows() == 0) {
      throw StorageError(ErrorKind::kNotFound,
                         "put map: robot " + std::to_string(map.robot_id) + " not found");
    }
    record.id = db.query(
                      "INSERT INTO maps(robot_id, params_json, params_hash, status, "
                      "sample_count, created_unix_ms, checksum) "
                      "VALUES($1, $2, $3, $4, $5, $6, $7) RETURNING id",
                      Params()
                          .add(record.robot_id)
                          .add(record.params_json)
                          .add(record.params_hash)
                          .add(record.status)
                          .add(record.sample_count)
                          .add(record.created_unix_ms)
                          .add(record.checksum),
                      "insert map")
                    .int64(0, 0);
    impl_->after_write("insert map");

    for (std::size_t i = 0; i < map.blobs.size(); ++i) {
      const Blob& blob = map.blobs[i];
      db.query("INSERT INTO map_blobs(map_id, kind, seq, sha256, data) VALUES($1, $2, $3, $4, $5)",
               Params()
                   .add(record.id)
                   .add(blob.kind)
                   .add(blob.seq)
                   .add(digests[i].sha256)
                   .add_bytea(blob.data),
               "insert map blob");
      if (impl_->options.test_after_blob_insert) impl_->options.test_after_blob_insert(i + 1);
      impl_->after_write("insert map blob");
    }
    for (const RefinedExtremeRow& row : map.refined) {
      db.query(
          "INSERT INTO map_refined_extremes(map_id, cuboid, direction, figure, sampled, "
          "sampled_sample, refined, q, reference_point_x, reference_point_y, reference_point_z, "
          "improved, evaluations) VALUES($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11, $12, $13)",
          Params()
              .add(record.id)
              .add(std::int64_t{row.cuboid})
              .add(std::int64_t{row.direction})
              .add(row.figure)
              .add(row.sampled)
              .add(row.sampled_sample)
              .add(row.refined)
              .add_bytea(rules::encode_doubles(row.q))
              .add(row.reference_point_m[0])
              .add(row.reference_point_m[1])
              .add(row.reference_point_m[2])
              .add(std::int64_t{row.improved ? 1 : 0})
              .add(row.evaluations),
          "insert refined extreme");
    }
    if (!map.figures.empty()) {
      db.query("INSERT INTO map_figures(map_id, sha256, data) VALUES($1, $2, $3)",
               Params().add(record.id).add(sha256_hex(map.figures)).add_bytea(map.figures),
               "insert map figures");
    }
    insert_figure_columns(db, record.id, map.figure_columns);
    notify(db, {StoreChange::Kind::kMapStored, record.robot_id, record.id});
    return record;  // visible to readers only once the transaction commits
  });
}

std::optional<MapRecord> PostgresStore::get_map(std::int64_t id) const {
  return impl_->read("get map", [&](Connection& db) {
    return first(select_maps(db, "get map", "WHERE id = $1", Params().add(id)));
  });
}

std::optional<MapRecord> PostgresStore::find_map(std::int64_t robot_id,
                                                 std::string_view params_hash) const {
  return impl_->read("find map", [&](Connection& db) {
    return first(select_maps(db, "find map", "WHERE robot_id = $1 AND params_hash = $2",
                             Params().add(robot_id).add(params_hash)));
  });
}

std::vector<MapRecord> PostgresStore::list_maps(std::optional<std::int64_t> robot_id) const {
  return impl_->read("list maps", [&](Connection& db) {
    return robot_id ? select_maps(db, "list maps", "WHERE robot_id = $1 ORDER BY id",
                                  Params().add(*robot_id))
                    : select_maps(db, "list maps", "ORDER BY id");
  });
}

bool PostgresStore::delete_map(std::int64_t id) {
  return impl_->write("delete map", [&](Connection& db) {
    const Result deleted = db.query("DELETE FROM maps WHERE id = $1 RETURNING robot_id",
                                    Params().add(id), "delete map");  // cascades
    impl_->after_write("delete map");
    if (deleted.rows() > 0) {
      notify(db, {StoreChange::Kind::kMapDeleted, deleted.int64(0, 0), id});
    }
    return deleted.rows() > 0;
  });
}

std::vector<Blob> PostgresStore::read_blobs(std::int64_t map_id, std::string_view kind) const {
  constexpr std::string_view kOperation = "read blobs";
  struct Row {
    Blob blob;
    std::string sha256;
  };
  std::vector<Row> rows = impl_->read(kOperation, [&](Connection& db) {
    require_map(db, kOperation, map_id);
    const Result found = db.query(
        "SELECT seq, sha256, data FROM map_blobs WHERE map_id = $1 AND kind = $2 ORDER BY seq",
        Params().add(map_id).add(kind), kOperation);
    std::vector<Row> out;
    out.reserve(static_cast<std::size_t>(found.rows()));
    for (int r = 0; r < found.rows(); ++r) {
      out.push_back({{std::string(kind), found.int64(r, 0), found.bytes(r, 2)}, found.bytes(r, 1)});
    }
    return out;
  });

  // Verify after the connection went back to the pool.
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

std::vector<RefinedExtremeRow> PostgresStore::read_refined(std::int64_t map_id) const {
  constexpr std::string_view kOperation = "read refined extremes";
  return impl_->read(kOperation, [&](Connection& db) {
    require_map(db, kOperation, map_id);
    const Result found = db.query(
        "SELECT cuboid, direction, figure, sampled, sampled_sample, refined, q, "
        "reference_point_x, reference_point_y, reference_point_z, improved, evaluations "
        "FROM map_refined_extremes WHERE map_id = $1 ORDER BY cuboid, direction, figure",
        Params().add(map_id), kOperation);
    std::vector<RefinedExtremeRow> rows;
    for (int r = 0; r < found.rows(); ++r) {
      RefinedExtremeRow row;
      row.cuboid = static_cast<std::int32_t>(found.int64(r, 0));
      row.direction = static_cast<std::int32_t>(found.int64(r, 1));
      row.figure = found.bytes(r, 2);
      row.sampled = found.real(r, 3);
      row.sampled_sample = found.int64(r, 4);
      row.refined = found.real(r, 5);
      row.q = rules::decode_doubles(found.bytes(r, 6), kOperation);
      for (int i = 0; i < 3; ++i) row.reference_point_m[i] = found.real(r, 7 + i);
      row.improved = found.int64(r, 10) != 0;
      row.evaluations = found.int64(r, 11);
      rows.push_back(std::move(row));
    }
    return rows;
  });
}

std::optional<std::string> PostgresStore::read_figures(std::int64_t map_id) const {
  constexpr std::string_view kOperation = "read map figures";
  struct Row {
    std::string sha256, data;
  };
  const std::optional<Row> row = impl_->read(kOperation, [&](Connection& db) {
    require_map(db, kOperation, map_id);
    const Result found = db.query("SELECT sha256, data FROM map_figures WHERE map_id = $1",
                                  Params().add(map_id), kOperation);
    return found.rows() == 0 ? std::nullopt
                             : std::optional<Row>(Row{found.bytes(0, 0), found.bytes(0, 1)});
  });
  if (!row) return std::nullopt;
  rules::check_figures_digest(map_id, row->sha256, row->data);
  return row->data;
}

std::vector<FigureColumn> PostgresStore::read_figure_columns(
    std::int64_t map_id, const std::vector<std::string>& names) const {
  constexpr std::string_view kOperation = "read map figures";
  struct Row {
    FigureColumn column;
    std::string sha256;
  };
  std::vector<Row> rows = impl_->read(kOperation, [&](Connection& db) {
    require_map(db, kOperation, map_id);
    std::vector<Row> found;
    if (names.empty()) {
      const Result all = db.query(
          "SELECT name, sha256, data FROM map_figure_columns WHERE map_id = $1 ORDER BY name "
          "COLLATE \"C\"",
          Params().add(map_id), kOperation);
      for (int r = 0; r < all.rows(); ++r)
        found.push_back({{all.bytes(r, 0), all.bytes(r, 2)}, all.bytes(r, 1)});
      return found;
    }
    for (const std::string& name : names) {
      const Result one =
          db.query("SELECT sha256, data FROM map_figure_columns WHERE map_id = $1 AND name = $2",
                   Params().add(map_id).add(name), kOperation);
      if (one.rows() > 0) found.push_back({{name, one.bytes(0, 1)}, one.bytes(0, 0)});
    }
    return found;
  });
  // Verified after the connection went back to the pool.
  std::vector<FigureColumn> columns;
  columns.reserve(rows.size());
  for (Row& row : rows) {
    rules::check_figure_column_digest(map_id, row.column.name, row.sha256, row.column.data);
    columns.push_back(std::move(row.column));
  }
  return columns;
}

bool PostgresStore::add_figure_columns(std::int64_t map_id,
                                       const std::vector<FigureColumn>& columns) {
  constexpr std::string_view kOperation = "add map figure columns";
  rules::validate(kOperation, columns);
  return impl_->write(kOperation, [&](Connection& db) {
    // Under the write lock, so two replicas adding the same map's columns add them once.
    if (db.query("SELECT 1 FROM maps WHERE id = $1", Params().add(map_id), kOperation).rows() == 0)
      return false;
    if (db.query("SELECT 1 FROM map_figure_columns WHERE map_id = $1 LIMIT 1", Params().add(map_id),
                 kOperation)
            .rows() > 0) {
      return false;
    }
    insert_figure_columns(db, map_id, columns);
    impl_->after_write(kOperation);
    return true;
  });
}

void PostgresStore::verify_map(std::int64_t map_id) const {
  impl_->read("verify map", [&](Connection& db) {
    const std::string where = "verify map: map " + std::to_string(map_id);
    const auto map = first(select_maps(db, "verify map", "WHERE id = $1", Params().add(map_id)));
    if (!map) throw StorageError(ErrorKind::kNotFound, where + " not found");
    const Result listed =
        db.query("SELECT kind, seq, sha256 FROM map_blobs WHERE map_id = $1 ORDER BY kind, seq",
                 Params().add(map_id), "verify map");
    // One blob in memory at a time, all from the transaction's snapshot.
    std::vector<BlobDigest> digests;
    for (int r = 0; r < listed.rows(); ++r) {
      BlobDigest digest{listed.bytes(r, 0), listed.int64(r, 1), listed.bytes(r, 2)};
      const Result data =
          db.query("SELECT data FROM map_blobs WHERE map_id = $1 AND kind = $2 AND seq = $3",
                   Params().add(map_id).add(digest.kind).add(digest.seq), "verify map");
      const std::string computed = sha256_hex(data.bytes(0, 0));
      if (computed != digest.sha256) rules::throw_blob_mismatch(where, digest, computed);
      digests.push_back(std::move(digest));
    }
    rules::check_map_checksum(where, *map, std::move(digests));
  });
}

void PostgresStore::check_writable(std::string_view operation) const {
  impl_->check_writable(operation);
}

}  // namespace safetymap::storage
