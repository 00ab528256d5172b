// What only the PostgreSQL store has: replicas opening one database at once, connections that
// are lost and come back, a server that cannot be reached, sessions opened read-only.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <atomic>
#include <condition_variable>
#include <future>
#include <memory>
#include <mutex>
#include <thread>

#include "backends.hpp"
#include "storage/deadline.hpp"
#include "storage/postgres/connection.hpp"
#include "storage/postgres/postgres_store.hpp"

namespace safetymap::storage {
namespace {

using test::make_map;
using test::make_robot;
using ::testing::ElementsAre;
using ::testing::HasSubstr;
using ::testing::Not;

class StoragePostgres : public ::testing::Test {
 protected:
  test::PostgresServer& server_ = test::shared_postgres();
  const std::string database_ = server_.create_database();
  const std::string dsn_ = server_.dsn(database_);
};

// Replicas starting at once: every open succeeds, exactly one creates the schema.
TEST_F(StoragePostgres, ConcurrentOpensOfAnEmptyDatabaseMigrateOnce) {
  constexpr int kReplicas = 4;
  std::atomic<int> created = 0;
  std::atomic<int> failed = 0;
  std::vector<std::thread> threads;
  for (int i = 0; i < kReplicas; ++i) {
    threads.emplace_back([&] {
      try {
        PostgresStore store(dsn_);
        if (store.created_schema()) ++created;
      } catch (const StorageError& error) {
        ADD_FAILURE() << error.what();
        ++failed;
      }
    });
  }
  for (std::thread& thread : threads) thread.join();
  EXPECT_EQ(failed.load(), 0);
  EXPECT_EQ(created.load(), 1);
  EXPECT_EQ(server_.query_int(database_, "SELECT count(*) FROM schema_meta"), 2);
}

// The prepared statements the server holds for this connection (the counting statement is one).
std::int64_t server_prepared(pg::Connection& db) {
  return db.query("SELECT count(*) FROM pg_prepared_statements", "count prepared").int64(0, 0);
}

// Each statement is prepared once per connection, by SQL text and parameter types, and the
// server holds exactly those; a failed statement and a roll-back leave them usable.
TEST_F(StoragePostgres, StatementsArePreparedOncePerConnectionByTextAndTypes) {
  pg::Connection db({dsn_, "", std::chrono::milliseconds(30000), 64});
  db.execute("CREATE TABLE t (k BIGINT PRIMARY KEY, v TEXT)", "create");
  EXPECT_EQ(db.statements_prepared(), 0);  // execute() prepares nothing
  constexpr std::string_view kInsert = "INSERT INTO t VALUES ($1, $2)";
  for (int k = 0; k < 100; ++k) {
    db.query(kInsert, pg::Params().add(k).add("v" + std::to_string(k)), "insert");
  }
  EXPECT_EQ(db.statements_prepared(), 1);
  for (const int k : {42, 7}) {
    const pg::Result row = db.query("SELECT v FROM t WHERE k = $1", pg::Params().add(k), "select");
    ASSERT_EQ(row.rows(), 1);
    EXPECT_EQ(row.bytes(0, 0), "v" + std::to_string(k));
  }
  EXPECT_EQ(db.statements_prepared(), 2);
  // The same text with other parameter types is another statement; a NULL is sent as text.
  constexpr std::string_view kIsNull = "SELECT $1 IS NULL";
  EXPECT_FALSE(db.query(kIsNull, pg::Params().add(1), "int8").boolean(0, 0));
  EXPECT_FALSE(db.query(kIsNull, pg::Params().add("x"), "text").boolean(0, 0));
  EXPECT_TRUE(db.query(kIsNull, pg::Params().add_null(), "null").boolean(0, 0));
  EXPECT_EQ(db.statements_prepared(), 4);
  EXPECT_EQ(server_prepared(db), 5);
  EXPECT_EQ(db.statements_prepared(), 5);

  {
    pg::Transaction transaction(db, pg::kWriteMode, "duplicate");
    EXPECT_STORAGE_ERROR(db.query(kInsert, pg::Params().add(1).add("again"), "insert again"),
                         ErrorKind::kAlreadyExists, "insert again");
  }  // rolled back
  db.query(kInsert, pg::Params().add(100).add("v100"), "insert after");
  EXPECT_EQ(db.statements_prepared(), 5);
  EXPECT_EQ(server_prepared(db), 5);
  EXPECT_EQ(server_.query_int(database_, "SELECT count(*) FROM t"), 101);
}

TEST_F(StoragePostgres, TheStatementCacheKeepsToItsCap) {
  pg::Connection uncached({dsn_, "", std::chrono::milliseconds(30000), 0});
  for (int i = 0; i < 10; ++i) EXPECT_EQ(uncached.query("SELECT 1", "select").int64(0, 0), 1);
  EXPECT_EQ(uncached.statements_prepared(), 0);
  EXPECT_EQ(server_prepared(uncached), 0);

  pg::Connection two({dsn_, "", std::chrono::milliseconds(30000), 2});
  for (int round = 0; round < 5; ++round) {
    for (const int k : {1, 2, 3}) {
      EXPECT_EQ(two.query("SELECT " + std::to_string(k), "select").int64(0, 0), k);
    }
  }
  EXPECT_EQ(two.statements_prepared(), 2);  // the first two kept, the third sent unprepared
  EXPECT_EQ(server_prepared(two), 2);
}

TEST_F(StoragePostgres, ErrorsNameTheDatabase) {
  PostgresStore store(server_.uri(database_));
  EXPECT_EQ(store.description(),
            "PostgreSQL host " + server_.socket_dir() + " port 5432 dbname " + database_);
}

// An unreachable server: kIo naming host, port and database, never the password (given in the
// DSN or apart).
TEST_F(StoragePostgres, UnreachableDatabaseIsNamedButItsPasswordNeverShown) {
  const std::string nowhere = server_.socket_dir() + "/nowhere";
  PostgresStoreOptions options;
  options.password = "hunter2";
  for (const std::string& dsn :
       {"host=" + nowhere + " port=5999 dbname=plant password=hunter2",
        "postgresql://robot:hunter2@/plant?host=" + nowhere + "&port=5999"}) {
    SCOPED_TRACE(dsn);
    try {
      PostgresStore store(dsn, options);
      ADD_FAILURE() << "opened";
    } catch (const StorageError& error) {
      EXPECT_EQ(error.kind(), ErrorKind::kIo);
      EXPECT_THAT(error.what(), HasSubstr("cannot connect to PostgreSQL host " + nowhere +
                                          " port 5999 dbname plant: "));
      EXPECT_THAT(error.what(), Not(HasSubstr("hunter2")));
    }
  }
}

// libpq quotes parts of a malformed string in its messages; none of them is shown.
TEST_F(StoragePostgres, MalformedDsnIsRefusedWithoutEchoingIt) {
  try {
    PostgresStore store("host=/tmp password=hunter2 hunter3");
    ADD_FAILURE() << "opened";
  } catch (const StorageError& error) {
    EXPECT_EQ(error.kind(), ErrorKind::kInvalidArgument);
    EXPECT_THAT(error.what(), HasSubstr("PostgreSQL connection string: missing \"...\" after "
                                        "\"...\" in connection info string"));
    EXPECT_THAT(error.what(), Not(HasSubstr("hunter")));
  }
}

// The DSN's keywords reach libpq as given: sslmode is checked by libpq (it ignores TLS on a Unix
// socket, so the test cluster cannot show "require" refused), application_name reaches the
// server.
TEST_F(StoragePostgres, DsnKeywordsPassThroughToLibpq) {
  EXPECT_NO_THROW(PostgresStore(dsn_ + " sslmode=disable"));
  try {
    PostgresStore store(dsn_ + " sslmode=sometimes");
    ADD_FAILURE() << "libpq took an invalid sslmode";
  } catch (const StorageError& error) {
    EXPECT_EQ(error.kind(), ErrorKind::kIo);
    EXPECT_THAT(error.what(), HasSubstr("invalid sslmode value: \"sometimes\""));
  }
  PostgresStore named(server_.uri(database_) + "&application_name=cell7");
  named.list_robots();
  EXPECT_GE(server_.query_int("postgres",
                              "SELECT count(*) FROM pg_stat_activity WHERE application_name = "
                              "'cell7'"),
            1);
}

TEST_F(StoragePostgres, ReadOnlyStoreServesReadsAndRefusesWrites) {
  RobotRecord robot;
  MapRecord map;
  const NewMap new_map = make_map(1, "p", 2, 100, 1);
  {
    PostgresStore store(dsn_);
    robot = store.put_robot(make_robot("arm"));
    map = store.put_map(new_map);
  }
  PostgresStoreOptions options;
  options.read_only = true;
  PostgresStore store(dsn_, options);
  EXPECT_THAT(store.list_robots(), ElementsAre(robot));
  EXPECT_EQ(store.read_blobs(map.id, "samples"), test::blobs_of_kind(new_map, "samples"));
  const std::string read_only =
      "the database " + store.description() + " is read-only (opened read-only)";
  EXPECT_STORAGE_ERROR(store.put_robot(make_robot("other", 2)), ErrorKind::kReadOnly,
                       "put robot: " + read_only);
  EXPECT_STORAGE_ERROR(store.delete_map(map.id), ErrorKind::kReadOnly, "delete map: " + read_only);
  EXPECT_STORAGE_ERROR(store.check_writable("build map"), ErrorKind::kReadOnly,
                       "build map: " + read_only);
  EXPECT_EQ(store.put_map(new_map), map);  // an existing map is found without writing
}

// The server ends every session (as on a restart): reads and writes replace their pooled
// connections by themselves. A write cut off inside its transaction fails with kIo naming the
// database, stores nothing, and the next write succeeds.
TEST_F(StoragePostgres, LostConnectionsAreReplaced) {
  bool cut_off = false;
  PostgresStoreOptions options;
  // pg_terminate_backend with a timeout returns once the sessions are gone.
  const auto end_sessions = [&] {
    server_.execute(
        "postgres",
        "SELECT pg_terminate_backend(pid, 10000) FROM pg_stat_activity WHERE datname = '" +
            database_ + "'");
  };
  options.test_after_write = [&](std::string_view) {
    if (cut_off) end_sessions();
  };
  PostgresStore store(dsn_, options);
  const RobotRecord robot = store.put_robot(make_robot("arm"));
  end_sessions();
  EXPECT_EQ(store.get_robot(robot.id), robot);
  end_sessions();
  EXPECT_TRUE(store.delete_robot(robot.id));  // a write first after the loss

  cut_off = true;
  try {
    store.put_robot(make_robot("other", 2));
    ADD_FAILURE() << "the write went through a terminated session";
  } catch (const StorageError& error) {
    EXPECT_EQ(error.kind(), ErrorKind::kIo);
    EXPECT_THAT(error.what(), HasSubstr("lost the connection to " + store.description()));
  }
  cut_off = false;
  EXPECT_TRUE(store.list_robots().empty());
  EXPECT_EQ(store.put_robot(make_robot("other", 2)).name, "other");
}

// A writer waits for another replica's write lock (its advisory lock key, "SMAPWRIT") at most
// busy_timeout, then kBusy.
TEST_F(StoragePostgres, WriteLockHeldElsewhereGivesBusyAfterTheTimeout) {
  PostgresStoreOptions options;
  options.busy_timeout = std::chrono::milliseconds(200);
  PostgresStore store(dsn_, options);
  PGconn* holder = PQconnectdb(dsn_.c_str());
  ASSERT_EQ(PQstatus(holder), CONNECTION_OK);
  PQclear(PQexec(holder, "BEGIN"));
  PQclear(PQexec(holder, "SELECT pg_advisory_xact_lock(6002525691672938836)"));
  EXPECT_STORAGE_ERROR(store.put_robot(make_robot("arm")), ErrorKind::kBusy,
                       "put robot: wait for the write lock: canceling statement due to lock "
                       "timeout");
  PQclear(PQexec(holder, "ROLLBACK"));
  PQfinish(holder);
  EXPECT_EQ(store.put_robot(make_robot("arm")).name, "arm");
}

// A live server that is slow (here: a table locked by another session) stops the statement
// itself at the deadline (statement_timeout, kBusy): the connection stays in the pool, and no
// stall is reported, since the server answered.
TEST_F(StoragePostgres, SlowStatementIsStoppedByTheServerAtTheDeadline) {
  std::atomic<int> stalls{0};
  PostgresStoreOptions options;
  options.on_stall = [&](const DatabaseStall&) { ++stalls; };
  PostgresStore store(dsn_, options);
  store.list_robots();
  PGconn* holder = PQconnectdb(dsn_.c_str());
  ASSERT_EQ(PQstatus(holder), CONNECTION_OK);
  PQclear(PQexec(holder, "BEGIN"));
  PQclear(PQexec(holder, "LOCK TABLE robots IN ACCESS EXCLUSIVE MODE"));
  {
    const DatabaseDeadline deadline(std::chrono::steady_clock::now() + std::chrono::seconds(1));
    EXPECT_STORAGE_ERROR(store.list_robots(), ErrorKind::kBusy,
                         "list robots: canceling statement due to statement timeout");
  }
  PQclear(PQexec(holder, "ROLLBACK"));
  PQfinish(holder);
  EXPECT_TRUE(store.list_robots().empty());
  EXPECT_EQ(
      server_.query_int("postgres", "SELECT count(*) FROM pg_stat_activity WHERE datname = '" +
                                        database_ + "' AND application_name = 'safetymapd'"),
      1);  // the one connection, reused
  EXPECT_EQ(stalls.load(), 0);
}

// Resumes the cluster at the end of a test that froze it, also after a failed assertion.
struct Thaw {
  test::PostgresServer& server;
  ~Thaw() { server.thaw(); }
};

// A store call runs on its own thread; the test thaws the cluster after `seconds` if it has not
// returned (a hang then fails the test instead of blocking it).
template <typename Call>
auto bounded_call(test::PostgresServer& server, double seconds, Call call) {
  auto result = std::async(std::launch::async, call);
  if (result.wait_for(std::chrono::duration<double>(seconds)) != std::future_status::ready) {
    ADD_FAILURE() << "the store call did not return in " << seconds << " s";
    server.thaw();
  }
  return result.get();
}

// A server that answers nothing (its processes stopped): a read fails kIo naming the database at
// the thread's deadline, or after `timeout` without one; the stall is reported once, and once
// when the database answers again.
TEST_F(StoragePostgres, StalledServerFailsCallsAtTheirDeadlineAndIsReportedOnce) {
  std::mutex mutex;
  std::vector<DatabaseStall> reports;
  PostgresStoreOptions options;
  options.timeout = std::chrono::milliseconds(500);
  options.on_stall = [&](const DatabaseStall& stall) {
    std::lock_guard lock(mutex);
    reports.push_back(stall);
  };
  PostgresStore store(dsn_, options);
  const RobotRecord robot = store.put_robot(make_robot("arm"));
  const Thaw thaw{server_};
  server_.freeze();
  const std::string failure = bounded_call(server_, 10, [&] {
    const DatabaseDeadline deadline(std::chrono::steady_clock::now() +
                                    std::chrono::milliseconds(300));
    try {
      store.get_robot(robot.id);
      return std::string("answered");
    } catch (const StorageError& error) {
      return std::string(to_string(error.kind())) + ": " + error.what();
    }
  });
  EXPECT_THAT(failure, HasSubstr("io: get robot: begin: no answer from " + store.description()));
  const std::string without_deadline = bounded_call(server_, 10, [&] {
    try {
      store.list_maps(std::nullopt);  // a new connection: the pooled one was dropped
      return std::string("answered");
    } catch (const StorageError& error) {
      return std::string(to_string(error.kind())) + ": " + error.what();
    }
  });
  EXPECT_THAT(without_deadline,
              HasSubstr("io: list maps: connect: no answer from " + store.description()));
  server_.thaw();
  EXPECT_EQ(store.get_robot(robot.id), robot);
  std::lock_guard lock(mutex);
  ASSERT_EQ(reports.size(), 2u);
  EXPECT_TRUE(reports[0].stalled);
  EXPECT_EQ(reports[0].database, store.description());
  EXPECT_EQ(reports[0].operation, "get robot");
  EXPECT_GE(reports[0].duration, std::chrono::milliseconds(300));
  EXPECT_FALSE(reports[1].stalled);
}

// A server that stops answering while a large blob is being sent: the send stops at the deadline
// too (non-blocking; the socket's buffer holds far less than the blob), the write fails kIo, and
// nothing of the map is stored.
TEST_F(StoragePostgres, WriteToAStalledServerStopsSendingAtTheDeadline) {
  PostgresStoreOptions options;
  options.timeout = std::chrono::seconds(2);  // the first blob is stored before the stall
  options.test_after_blob_insert = [&](std::size_t blobs) {
    if (blobs == 1) server_.freeze();
  };
  PostgresStore store(dsn_, options);
  const RobotRecord robot = store.put_robot(make_robot("arm"));
  const Thaw thaw{server_};
  const std::string failure = bounded_call(server_, 10, [&] {
    try {
      store.put_map(make_map(robot.id, "big", 2, 4 << 20, 7));  // 4 MiB: more than a socket holds
      return std::string("stored");
    } catch (const StorageError& error) {
      return std::string(to_string(error.kind())) + ": " + error.what();
    }
  });
  EXPECT_THAT(failure, HasSubstr("io: insert map blob: no answer from " + store.description()));
  server_.thaw();
  EXPECT_TRUE(store.list_maps(std::nullopt).empty());
}

// Collects the changes a store reports, for bounded waits.
class ChangeLog {
 public:
  void add(const StoreChange& change) {
    std::lock_guard lock(mutex_);
    changes_.push_back(change);
    changed_.notify_all();
  }
  // Waits (at most 10 s) until `count` changes arrived; returns them all.
  std::vector<StoreChange> wait_for(std::size_t count) {
    std::unique_lock lock(mutex_);
    changed_.wait_for(lock, std::chrono::seconds(10), [&] { return changes_.size() >= count; });
    return changes_;
  }

 private:
  std::mutex mutex_;
  std::condition_variable changed_;
  std::vector<StoreChange> changes_;
};

// Every committed write of another store (replica) on the database reaches a watching store, in
// commit order; a rolled-back one does not. After its listener is cut off, it reconnects by
// itself and reports kMissed.
TEST_F(StoragePostgres, WatchersLearnOfEveryCommittedWrite) {
  using Kind = StoreChange::Kind;
  PostgresStore watching(dsn_);
  ChangeLog log;
  watching.watch_changes([&](const StoreChange& change) { log.add(change); });
  ASSERT_EQ(log.wait_for(1).size(), 1u);  // kMissed: listening from now on

  PostgresStoreOptions failing;
  failing.test_after_write = [](std::string_view step) {
    if (step == "insert map") throw std::runtime_error("injected failure");
  };
  PostgresStore other(dsn_, failing);
  const RobotRecord robot = other.put_robot(make_robot("arm"));
  EXPECT_THROW(other.put_map(make_map(robot.id, "p", 1, 10, 1)), std::runtime_error);
  const MapRecord map = watching.put_map(make_map(robot.id, "q", 1, 10, 2));
  EXPECT_TRUE(watching.delete_map(map.id));
  EXPECT_TRUE(other.delete_robot(robot.id));
  EXPECT_THAT(log.wait_for(5), ElementsAre(StoreChange{Kind::kMissed, 0, 0},
                                           StoreChange{Kind::kRobotStored, robot.id, 0},
                                           StoreChange{Kind::kMapStored, robot.id, map.id},
                                           StoreChange{Kind::kMapDeleted, robot.id, map.id},
                                           StoreChange{Kind::kRobotDeleted, robot.id, 0}));

  server_.execute("postgres",
                  "SELECT pg_terminate_backend(pid, 10000) FROM pg_stat_activity WHERE query = "
                  "'LISTEN safetymap_changes' AND datname = '" +
                      database_ + "'");
  const std::vector<StoreChange> after = log.wait_for(7);
  ASSERT_EQ(after.size(), 7u);
  EXPECT_EQ(after[5].kind, Kind::kLost);
  EXPECT_EQ(after[6].kind, Kind::kMissed);
  // Stopped: no more calls, while a third store still learns of the next write.
  watching.watch_changes(nullptr);
  PostgresStore third(dsn_);
  ChangeLog third_log;
  third.watch_changes([&](const StoreChange& change) { third_log.add(change); });
  ASSERT_EQ(third_log.wait_for(1).size(), 1u);
  other.put_robot(make_robot("late", 2));
  EXPECT_EQ(third_log.wait_for(2).size(), 2u);
  EXPECT_EQ(log.wait_for(7).size(), 7u);
}

// A waiting claim_build passes on the holder's published progress, then gets the claim once the
// holder releases it.
TEST_F(StoragePostgres, WaitingClaimSeesTheHoldersProgress) {
  PostgresStore holder_store(dsn_), waiter_store(dsn_);
  std::unique_ptr<BuildClaim> held = holder_store.claim_build(1, "hash", {}, {});
  ASSERT_NE(held, nullptr);
  held->publish_progress("refining", 0.25);
  std::mutex mutex;
  std::vector<std::pair<std::string, double>> seen;
  std::atomic<bool> give_up{false};
  std::unique_ptr<BuildClaim> waited;
  std::thread waiter([&] {
    waited = waiter_store.claim_build(
        1, "hash", [&] { return give_up.load(); },
        [&](std::string_view phase, double fraction) {
          std::lock_guard lock(mutex);
          seen.emplace_back(phase, fraction);
        });
  });
  const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(10);
  const auto seen_count = [&] {
    std::lock_guard lock(mutex);
    return seen.size();
  };
  while (seen_count() == 0 && std::chrono::steady_clock::now() < until) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  held.reset();  // released: the waiter takes the claim
  waiter.join();
  EXPECT_NE(waited, nullptr);
  ASSERT_FALSE(seen.empty());
  EXPECT_EQ(seen.front().first, "refining");
  EXPECT_DOUBLE_EQ(seen.front().second, 0.25);
  // Another map's claim is not held, and a cancelled wait returns no claim.
  EXPECT_NE(holder_store.claim_build(1, "other", {}, {}), nullptr);
  give_up = true;
  EXPECT_EQ(holder_store.claim_build(1, "hash", [&] { return give_up.load(); }, {}), nullptr);
}

}  // namespace
}  // namespace safetymap::storage
