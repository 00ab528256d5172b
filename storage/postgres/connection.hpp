#pragma once
// A thin RAII layer over libpq. Statements are always parameterised (binary parameters and
// results), never built from values; every failure becomes a StorageError with
// "<operation>: <server message>". A Connection and its Results are used by one thread at a time.
//
// No wait is unbounded: connecting and every statement use libpq's asynchronous API and poll the
// socket until the thread's DatabaseDeadline (storage/deadline.hpp), or the target's timeout
// when none is set. A connection that missed its deadline is broken (never reused): its server
// may still be working on, or never have seen, what was sent.
#include <libpq-fe.h>

#include <chrono>
#include <cstdint>
#include <memory>
#include <string>
#include <string_view>
#include <unordered_map>
#include <utility>
#include <vector>

#include "storage/error.hpp"

namespace safetymap::storage::pg {

/// Where a connection goes: the DSN (a libpq URI or keyword string) exactly as given and the
/// password kept apart (passed as libpq's `password` keyword, never spliced into the DSN).
struct ConnectionTarget {
  std::string dsn;
  std::string password;  // empty: libpq's own sources (the DSN, PGPASSWORD, PGPASSFILE)
  /// How long connecting or a statement may wait when the thread has no DatabaseDeadline.
  std::chrono::milliseconds timeout{30000};
  /// Prepared statements each connection keeps (Connection::query); 0: none.
  std::size_t statement_cache = 64;
};

/// Connecting waits at most this long (or the DSN's connect_timeout), whatever the deadline.
inline constexpr std::chrono::seconds kConnectTimeout{10};
/// TCP keepalives and the user timeout libpq gets unless the DSN sets them: a peer that is gone
/// (a host down, a network cut) is noticed within about a minute even between statements.
inline constexpr const char* kKeepaliveKeywords[][2] = {
    {"keepalives", "1"},       {"keepalives_idle", "30"},     {"keepalives_interval", "10"},
    {"keepalives_count", "3"}, {"tcp_user_timeout", "60000"},
};

/// The database did not answer before the deadline (kIo): it is stalled or unreachable.
/// silence() is how long this wait went without a reply.
class Stalled : public StorageError {
 public:
  Stalled(const std::string& message, std::chrono::milliseconds silence)
      : StorageError(ErrorKind::kIo, message), silence_(silence) {}
  std::chrono::milliseconds silence() const { return silence_; }

 private:
  std::chrono::milliseconds silence_;
};

/// Maps a SQLSTATE (e.g. "23505") to the error kind a caller acts on.
ErrorKind classify_sqlstate(std::string_view sqlstate);

/// Parameters of one statement ($1, $2, ... in order). Values are copied.
class Params {
 public:
  Params& add(std::int64_t value);
  Params& add(int value) { return add(std::int64_t{value}); }
  Params& add(double value);  // NaN is sent as NULL
  Params& add(std::string_view text);
  Params& add(const std::string& text) { return add(std::string_view(text)); }
  Params& add(const char* text) { return add(std::string_view(text)); }
  Params& add_bytea(std::string_view bytes);
  Params& add_null();

  int size() const { return static_cast<int>(values_.size()); }
  const Oid* types() const { return types_.data(); }
  std::vector<const char*> pointers() const;
  const int* lengths() const { return lengths_.data(); }
  const int* formats() const { return formats_.data(); }

 private:
  Params& push(Oid type, std::string bytes, bool null = false);

  std::vector<std::string> values_;
  std::vector<bool> nulls_;
  std::vector<Oid> types_;
  std::vector<int> lengths_;
  std::vector<int> formats_;
};

/// The rows of a statement, in binary format. Rows and columns are 0-based.
class Result {
 public:
  explicit Result(PGresult* result) : result_(result, &PQclear) {}

  int rows() const { return PQntuples(result_.get()); }
  bool is_null(int row, int column) const;
  /// An int2, int4 or int8 column.
  std::int64_t int64(int row, int column) const;
  /// A float8 column; NULL reads as NaN.
  double real(int row, int column) const;
  /// A text or bytea column's bytes exactly as stored.
  std::string bytes(int row, int column) const;
  bool boolean(int row, int column) const;
  /// Rows changed by an INSERT/UPDATE/DELETE.
  std::int64_t changed_rows() const;

 private:
  std::unique_ptr<PGresult, void (*)(PGresult*)> result_;
};

/// One connection. Throws kIo (naming target.description, never the password) when the server
/// cannot be reached or refuses the login, Stalled when it does not answer in time. query()
/// prepares each statement once, by SQL text and parameter types, and runs the prepared one
/// after (up to target.statement_cache statements; beyond, a statement is sent unprepared):
/// prepared statements belong to the session, so they outlive transactions and roll-backs and
/// end with the connection.
class Connection {
 public:
  explicit Connection(const ConnectionTarget& target);
  Connection(Connection&&) noexcept = default;
  Connection& operator=(Connection&&) noexcept = default;

  /// Runs a parameterless SQL script (DDL, SET). Several statements may be given.
  void execute(std::string_view sql, std::string_view operation);
  /// Runs one statement with parameters (prepared on its first use); results come back in
  /// binary format.
  Result query(std::string_view sql, const Params& params, std::string_view operation);
  Result query(std::string_view sql, std::string_view operation) {
    return query(sql, Params{}, operation);
  }

  /// False once the connection is lost or missed a deadline (the pool then drops it), or while
  /// a transaction is open.
  bool healthy() const;
  /// False once the connection is lost or missed a deadline: nothing more is sent on it.
  bool usable() const;
  /// The deadline of the next statement: the thread's DatabaseDeadline, else the target's
  /// timeout from now.
  std::chrono::steady_clock::time_point deadline() const;
  PGconn* handle() const { return conn_.get(); }
  /// "host H port P dbname D" as libpq resolved them (never a password).
  const std::string& description() const { return description_; }
  /// Statements prepared on this connection so far (the statement cache's misses).
  std::int64_t statements_prepared() const noexcept { return prepared_count_; }

 private:
  [[noreturn]] void fail(PGresult* result, std::string_view operation);
  // Flushes the statement just queued and returns its last result (a failed one throws).
  PGresult* exchange(std::string_view operation, std::chrono::steady_clock::time_point deadline);
  // Throws kIo without sending when the connection is broken or the deadline has passed.
  void check_sendable(std::chrono::steady_clock::time_point deadline,
                      std::string_view operation) const;
  // Waits for the socket until the deadline; throws Stalled (breaking the connection) after it.
  void wait_for(short events, std::chrono::steady_clock::time_point deadline,
                std::chrono::steady_clock::time_point sent, std::string_view operation);

  // The name of the statement prepared for sql and these parameter types, preparing it on first
  // use; nullptr once the cache is full (the statement is then sent unprepared).
  const std::string* prepared_name(std::string_view sql, const Params& params,
                                   std::string_view operation,
                                   std::chrono::steady_clock::time_point deadline);

  std::unique_ptr<PGconn, void (*)(PGconn*)> conn_{nullptr, &PQfinish};
  std::string description_;
  std::chrono::milliseconds timeout_{30000};
  std::size_t statement_cache_ = 64;
  // Parameter types and SQL text -> the prepared statement's name. Node-based: a value's address
  // survives rehashing.
  std::unordered_map<std::string, std::string> prepared_;
  std::int64_t prepared_count_ = 0;
  bool broken_ = false;  // lost (a failure without SQLSTATE) or past a deadline: never reused
};

/// The modes of the store's transactions: consistent reads, and writes (serialised by the
/// store's advisory locks).
inline constexpr std::string_view kReadMode = "ISOLATION LEVEL REPEATABLE READ READ ONLY";
inline constexpr std::string_view kWriteMode = "ISOLATION LEVEL READ COMMITTED";

/// A transaction: BEGIN with the given mode ("ISOLATION LEVEL REPEATABLE READ READ ONLY" ...)
/// and a statement_timeout of the time left before the connection's deadline (so that a live but
/// slow server stops the statement itself), rolled back in the destructor unless committed.
class Transaction {
 public:
  Transaction(Connection& connection, std::string_view mode, std::string_view operation);
  ~Transaction();
  Transaction(const Transaction&) = delete;
  Transaction& operator=(const Transaction&) = delete;

  void commit();

 private:
  Connection& connection_;
  std::string operation_;
  bool done_ = false;
};

}  // namespace safetymap::storage::pg
