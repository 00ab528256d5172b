#pragma once
// A thin RAII layer over libpq. Statements are always parameterised (PQexecParams, binary
// parameters and results), never built from values; every failure becomes a StorageError with
// "<operation>: <server message>". A Connection and its Results are used by one thread at a time.
#include <libpq-fe.h>

#include <cstdint>
#include <memory>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "storage/error.hpp"

namespace safetymap::storage::pg {

/// Where a connection goes: the DSN (a libpq URI or keyword string) exactly as given and the
/// password kept apart (passed as libpq's `password` keyword, never spliced into the DSN).
struct ConnectionTarget {
  std::string dsn;
  std::string password;  // empty: libpq's own sources (the DSN, PGPASSWORD, PGPASSFILE)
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
/// cannot be reached or refuses the login.
class Connection {
 public:
  explicit Connection(const ConnectionTarget& target);
  Connection(Connection&&) noexcept = default;
  Connection& operator=(Connection&&) noexcept = default;

  /// Runs a parameterless SQL script (DDL, SET). Several statements may be given.
  void execute(std::string_view sql, std::string_view operation);
  /// Runs one statement with parameters; results come back in binary format.
  Result query(std::string_view sql, const Params& params, std::string_view operation);
  Result query(std::string_view sql, std::string_view operation) {
    return query(sql, Params{}, operation);
  }

  /// False once the connection is lost (the pool then drops it).
  bool healthy() const;
  PGconn* handle() const { return conn_.get(); }
  /// "host H port P dbname D" as libpq resolved them (never a password).
  const std::string& description() const { return description_; }

 private:
  [[noreturn]] void fail(PGresult* result, std::string_view operation);

  std::unique_ptr<PGconn, void (*)(PGconn*)> conn_{nullptr, &PQfinish};
  std::string description_;
  bool broken_ = false;  // a failure without SQLSTATE: never reused
};

/// A transaction: BEGIN with the given mode ("ISOLATION LEVEL REPEATABLE READ READ ONLY" ...),
/// rolled back in the destructor unless committed.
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
