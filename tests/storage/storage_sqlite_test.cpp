// The RAII SQLite wrapper: statements, bindings, transactions and error reporting.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "storage/sqlite/database.hpp"
#include "test_util.hpp"

namespace safetymap::storage {
namespace {

using test::TempDir;
using ::testing::HasSubstr;

constexpr int kReadWrite = SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE;

TEST(StorageSqlite, BindsAndReadsEveryType) {
  Database db(":memory:", kReadWrite);
  db.execute("CREATE TABLE t (i INTEGER, d REAL, s TEXT, b BLOB, n INTEGER)", "create");
  const std::string blob("\0\1\0\xff", 4);
  Statement insert(db, "INSERT INTO t VALUES (?, ?, ?, ?, ?)", "insert");
  insert.bind(1, std::int64_t{-9007199254740993}).bind(2, 0.1).bind(3, "h\xc3\xa9llo");
  insert.bind_blob(4, blob).bind_null(5).run();

  Statement select(db, "SELECT i, d, s, b, n FROM t", "select");
  ASSERT_TRUE(select.step());
  EXPECT_EQ(select.column_count(), 5);
  EXPECT_EQ(select.column_int64(0), -9007199254740993);
  EXPECT_EQ(select.column_double(1), 0.1);
  EXPECT_EQ(select.column_text(2), "h\xc3\xa9llo");
  EXPECT_EQ(select.column_blob(3), blob);
  EXPECT_TRUE(select.column_is_null(4));
  EXPECT_FALSE(select.step());
}

TEST(StorageSqlite, EmptyBlobIsNotNull) {
  Database db(":memory:", kReadWrite);
  Statement select(db, "SELECT typeof(?), length(?1)", "select");
  select.bind_blob(1, "");
  ASSERT_TRUE(select.step());
  EXPECT_EQ(select.column_text(0), "blob");
  EXPECT_EQ(select.column_int64(1), 0);
}

TEST(StorageSqlite, BindsByNameAndResetsForReuse) {
  Database db(":memory:", kReadWrite);
  Statement select(db, "SELECT :a + :b", "add");
  for (std::int64_t i = 0; i < 3; ++i) {
    select.bind(":a", i).bind(":b", std::int64_t{10});
    ASSERT_TRUE(select.step());
    EXPECT_EQ(select.column_int64(0), i + 10);
    select.reset();
  }
  EXPECT_STORAGE_ERROR(select.parameter_index(":missing"), ErrorKind::kInvalidArgument,
                       "add: no SQL parameter named :missing");
}

TEST(StorageSqlite, StatementsOfTheSameTextArePreparedOncePerConnection) {
  Database db(":memory:", kReadWrite);
  db.execute("CREATE TABLE t (k INTEGER PRIMARY KEY, v TEXT)", "create");
  const std::int64_t after_create = db.statements_prepared();
  for (int k = 0; k < 100; ++k) {
    Statement insert(db, "INSERT INTO t VALUES (?, ?)", "insert");
    insert.bind(1, k).bind(2, "v" + std::to_string(k)).run();
  }
  EXPECT_EQ(db.statements_prepared(), after_create + 1);
  // A reused statement starts reset, with no bindings left from its last use.
  {
    Statement select(db, "SELECT v, ?2 IS NULL FROM t WHERE k = ?1", "select");
    select.bind(1, 42).bind(2, "left over");
    ASSERT_TRUE(select.step());
    EXPECT_EQ(select.column_text(0), "v42");
    EXPECT_EQ(select.column_int64(1), 0);
  }
  {
    Statement select(db, "SELECT v, ?2 IS NULL FROM t WHERE k = ?1", "select");
    select.bind(1, 7);
    ASSERT_TRUE(select.step());
    EXPECT_EQ(select.column_text(0), "v7");
    EXPECT_EQ(select.column_int64(1), 1);  // ?2 unbound again
  }
  EXPECT_EQ(db.statements_prepared(), after_create + 2);
  // The same text nested: the inner one gets its own statement, and both step independently.
  {
    Statement outer(db, "SELECT k FROM t ORDER BY k", "outer");
    ASSERT_TRUE(outer.step());
    Statement inner(db, "SELECT k FROM t ORDER BY k", "inner");
    ASSERT_TRUE(inner.step());
    ASSERT_TRUE(inner.step());
    EXPECT_EQ(inner.column_int64(0), 1);
    EXPECT_EQ(outer.column_int64(0), 0);
  }
  EXPECT_EQ(db.statements_prepared(), after_create + 4);
  {
    Statement again(db, "SELECT k FROM t ORDER BY k", "again");  // the cached one, reset
    ASSERT_TRUE(again.step());
    EXPECT_EQ(again.column_int64(0), 0);
  }
  EXPECT_EQ(db.statements_prepared(), after_create + 4);
}

TEST(StorageSqlite, TheStatementCacheKeepsToItsCap) {
  Database uncached(":memory:", kReadWrite, 0);
  for (int k = 0; k < 10; ++k) Statement(uncached, "SELECT 1", "select").step();
  EXPECT_EQ(uncached.statements_prepared(), 10);

  Database two(":memory:", kReadWrite, 2);
  for (int round = 0; round < 5; ++round) {
    for (const char* sql : {"SELECT 1", "SELECT 2", "SELECT 3"}) {
      Statement select(two, sql, "select");
      ASSERT_TRUE(select.step());
    }
  }
  EXPECT_EQ(two.statements_prepared(), 2 + 5);  // the first two kept, the third every time
}

TEST(StorageSqlite, ErrorsNameTheOperationAndCarryExtendedCodes) {
  Database db(":memory:", kReadWrite);
  EXPECT_STORAGE_ERROR(Statement(db, "SELEC 1", "parse query"), ErrorKind::kInternal,
                       "parse query: near \"SELEC\": syntax error");
  db.execute("CREATE TABLE t (name TEXT UNIQUE)", "create");
  db.execute("INSERT INTO t VALUES ('x')", "insert");
  try {
    db.execute("INSERT INTO t VALUES ('x')", "insert robot name");
    FAIL() << "expected a constraint error";
  } catch (const SqliteError& error) {  // the SQLite backend's error keeps its code
    EXPECT_EQ(error.kind(), ErrorKind::kAlreadyExists);
    EXPECT_EQ(error.extended_code(), SQLITE_CONSTRAINT_UNIQUE);
    EXPECT_THAT(error.what(), HasSubstr("insert robot name: UNIQUE constraint failed: t.name"));
  }
}

TEST(StorageSqlite, ClassifiesResultCodes) {
  EXPECT_EQ(classify_sqlite_code(SQLITE_BUSY_SNAPSHOT), ErrorKind::kBusy);
  EXPECT_EQ(classify_sqlite_code(SQLITE_FULL), ErrorKind::kFull);
  EXPECT_EQ(classify_sqlite_code(SQLITE_READONLY_DBMOVED), ErrorKind::kReadOnly);
  EXPECT_EQ(classify_sqlite_code(SQLITE_IOERR_FSYNC), ErrorKind::kIo);
  EXPECT_EQ(classify_sqlite_code(SQLITE_CORRUPT_INDEX), ErrorKind::kCorrupt);
  EXPECT_EQ(classify_sqlite_code(SQLITE_NOTADB), ErrorKind::kCorrupt);
  EXPECT_EQ(classify_sqlite_code(SQLITE_CONSTRAINT_FOREIGNKEY), ErrorKind::kInvalidArgument);
  EXPECT_EQ(classify_sqlite_code(SQLITE_CONSTRAINT_PRIMARYKEY), ErrorKind::kAlreadyExists);
  EXPECT_EQ(to_string(ErrorKind::kSchemaTooNew), "schema_too_new");
}

TEST(StorageSqlite, OpenFailureNamesThePath) {
  EXPECT_STORAGE_ERROR(Database("/nonexistent-dir/x.db", kReadWrite), ErrorKind::kIo,
                       "open /nonexistent-dir/x.db: unable to open database file");
}

TEST(StorageSqlite, TransactionRollsBackUnlessCommitted) {
  Database db(":memory:", kReadWrite);
  db.execute("CREATE TABLE t (x INTEGER)", "create");
  {
    Transaction transaction(db, Transaction::Mode::kImmediate, "abandoned");
    db.execute("INSERT INTO t VALUES (1)", "insert");
    EXPECT_TRUE(db.in_transaction());
  }
  EXPECT_FALSE(db.in_transaction());
  EXPECT_EQ(test::query_int(db, "SELECT count(*) FROM t"), 0);
  {
    Transaction transaction(db, Transaction::Mode::kImmediate, "kept");
    db.execute("INSERT INTO t VALUES (2)", "insert");
    transaction.commit();
  }
  EXPECT_EQ(test::query_int(db, "SELECT count(*) FROM t"), 1);
}

// BEGIN IMMEDIATE takes the write lock at once: a second writer is refused at BEGIN (here with a
// zero busy timeout) while a WAL reader still reads the last committed state.
TEST(StorageSqlite, ImmediateTransactionTakesTheWriteLockAtBegin) {
  TempDir dir;
  const std::string path = dir.file("lock.db");
  Database first(path, kReadWrite);
  first.query_text("PRAGMA journal_mode = WAL", "wal");
  first.execute("CREATE TABLE t (x INTEGER); INSERT INTO t VALUES (1)", "setup");

  Database second(path, SQLITE_OPEN_READWRITE);
  second.set_busy_timeout(std::chrono::milliseconds(0));
  Database reader(path, SQLITE_OPEN_READONLY);

  Transaction writing(first, Transaction::Mode::kImmediate, "first writer");
  first.execute("INSERT INTO t VALUES (2)", "insert");
  try {
    Transaction blocked(second, Transaction::Mode::kImmediate, "second writer");
    FAIL() << "second writer got the lock";
  } catch (const SqliteError& error) {  // the SQLite backend's error keeps its code
    EXPECT_EQ(error.kind(), ErrorKind::kBusy);
    EXPECT_EQ(error.extended_code() & 0xff, SQLITE_BUSY);
    EXPECT_THAT(error.what(), HasSubstr("second writer: begin transaction: database is locked"));
  }
  EXPECT_EQ(test::query_int(reader, "SELECT count(*) FROM t"), 1);
  writing.commit();
  EXPECT_EQ(test::query_int(reader, "SELECT count(*) FROM t"), 2);
}

TEST(StorageSqlite, ReadOnlyConnectionRefusesWrites) {
  TempDir dir;
  const std::string path = dir.file("ro.db");
  Database(path, kReadWrite).execute("CREATE TABLE t (x INTEGER)", "create");
  Database db(path, SQLITE_OPEN_READONLY);
  EXPECT_TRUE(db.read_only());
  EXPECT_STORAGE_ERROR(db.execute("INSERT INTO t VALUES (1)", "insert row"), ErrorKind::kReadOnly,
                       "insert row: attempt to write a readonly database");
}

}  // namespace
}  // namespace safetymap::storage
