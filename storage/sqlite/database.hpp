#pragma once
// A thin RAII layer over the SQLite C API. Only prepared statements; every failure becomes a
// SqliteError carrying the extended result code and "<operation>: <sqlite message>".
// A Database and its Statements must be used by one thread at a time.
#include <sqlite3.h>

#include <chrono>
#include <cstdint>
#include <string>
#include <string_view>
#include <unordered_map>

#include "storage/error.hpp"

namespace safetymap::storage {

/// Maps an SQLite (extended) result code to the error kind a caller acts on.
ErrorKind classify_sqlite_code(int code);

/// A StorageError that SQLite reported, with its extended result code (tests and logs; callers
/// act on the kind).
class SqliteError : public StorageError {
 public:
  SqliteError(int extended_code, const std::string& message)
      : StorageError(classify_sqlite_code(extended_code), message), extended_code_(extended_code) {}
  int extended_code() const noexcept { return extended_code_; }

 private:
  int extended_code_;
};

/// `error` again with another message: a SqliteError keeps its result code.
[[noreturn]] void rethrow_with_message(const StorageError& error, const std::string& message);

/// Throws StorageError for rc, using db's error message when db is not null.
[[noreturn]] void throw_sqlite_error(sqlite3* db, int rc, std::string_view operation);

/// One connection. flags are SQLITE_OPEN_* (e.g. SQLITE_OPEN_READONLY); extended result codes are
/// always enabled. The connection keeps up to `statement_cache` prepared statements (by SQL
/// text) for reuse: a Statement of the same text borrows the cached one instead of preparing it
/// again, and hands it back reset. Beyond the cap, or while the cached one is in use (a nested
/// statement of the same text), a Statement prepares its own.
class Database {
 public:
  static constexpr std::size_t kDefaultStatementCache = 64;
  Database(const std::string& path, int flags,
           std::size_t statement_cache = kDefaultStatementCache);
  ~Database();
  Database(Database&& other) noexcept;
  Database& operator=(Database&& other) noexcept;
  Database(const Database&) = delete;
  Database& operator=(const Database&) = delete;

  sqlite3* handle() const noexcept { return db_; }
  const std::string& path() const noexcept { return path_; }
  /// True when writes are impossible (opened read-only, or the file could not be opened for write).
  bool read_only() const;
  /// True inside an explicit transaction.
  bool in_transaction() const;

  void set_busy_timeout(std::chrono::milliseconds timeout);
  /// Runs each statement of a parameterless SQL script (DDL, pragmas) in turn.
  void execute(std::string_view sql, std::string_view operation);
  /// Runs a single-row query such as a pragma and returns its first column as text ("" if none).
  std::string query_text(std::string_view sql, std::string_view operation);
  std::int64_t last_insert_rowid() const;
  /// Rows changed by the last INSERT/UPDATE/DELETE.
  std::int64_t changes() const;
  /// Statements prepared on this connection so far (the statement cache's misses and the
  /// statements run by execute).
  std::int64_t statements_prepared() const noexcept { return prepared_; }

 private:
  friend class Statement;
  struct CachedStatement {
    sqlite3_stmt* stmt = nullptr;
    bool in_use = false;
  };
  void finalize_cache() noexcept;

  sqlite3* db_ = nullptr;
  std::string path_;
  std::size_t statement_cache_ = kDefaultStatementCache;
  // Node-based, so an entry's address survives rehashing and moves of the Database.
  std::unordered_map<std::string, CachedStatement> cache_;
  std::int64_t prepared_ = 0;
};

/// A prepared statement. Parameters are 1-based, columns 0-based (as in SQLite).
/// Text is copied on bind; blob bytes are NOT copied and must outlive the next step()/reset().
/// The statement may be its connection's cached one (Database): it must not outlive it.
class Statement {
 public:
  Statement(Database& db, std::string_view sql, std::string_view operation);
  ~Statement();
  Statement(Statement&& other) noexcept;
  Statement& operator=(Statement&& other) = delete;
  Statement(const Statement&) = delete;
  Statement& operator=(const Statement&) = delete;

  /// Index of a named parameter such as ":name"; throws kInvalidArgument if absent.
  int parameter_index(std::string_view name) const;

  Statement& bind(int index, std::int64_t value);
  Statement& bind(int index, int value) { return bind(index, std::int64_t{value}); }
  Statement& bind(int index, double value);
  Statement& bind(int index, std::string_view text);
  Statement& bind(int index, const char* text) { return bind(index, std::string_view(text)); }
  Statement& bind_blob(int index, std::string_view bytes);
  Statement& bind_null(int index);
  template <typename T>
  Statement& bind(std::string_view name, const T& value) {
    return bind(parameter_index(name), value);
  }
  Statement& bind_blob(std::string_view name, std::string_view bytes) {
    return bind_blob(parameter_index(name), bytes);
  }

  /// Advances: true when a row is available, false when done. Throws on error.
  bool step();
  /// Steps a statement that returns no rows (INSERT/UPDATE/DELETE/DDL).
  void run();
  /// Rewinds for re-execution and clears all bindings.
  void reset();

  int column_count() const;
  bool column_is_null(int column) const;
  std::int64_t column_int64(int column) const;
  double column_double(int column) const;
  std::string column_text(int column) const;
  /// Blob bytes exactly as stored (may contain NULs).
  std::string column_blob(int column) const;

 private:
  void check_bind(int rc, int index);

  sqlite3* db_ = nullptr;
  sqlite3_stmt* stmt_ = nullptr;
  bool* borrowed_ = nullptr;  // the cache entry's in_use flag when stmt_ is the cached one
  std::string operation_;
};

/// A transaction. kImmediate takes the write lock at BEGIN (so a writer waits for the busy
/// timeout at one well-defined point and never deadlocks upgrading a read); kDeferred is for
/// consistent multi-statement reads. Rolls back in the destructor unless committed.
class Transaction {
 public:
  enum class Mode { kDeferred, kImmediate };

  Transaction(Database& db, Mode mode, std::string_view operation);
  ~Transaction();
  Transaction(const Transaction&) = delete;
  Transaction& operator=(const Transaction&) = delete;

  void commit();

 private:
  Database& db_;
  std::string operation_;
  bool done_ = false;
};

}  // namespace safetymap::storage
