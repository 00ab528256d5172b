#pragma once
// The storage backends the store suites run against, behind one factory: each test gets a fresh
// database (an SQLite file in a temporary directory, or a new database in the binary's private
// PostgreSQL cluster), opens stores on it through open_store() (the --db parser) and reaches it
// with raw SQL as an external tool would. Suites are TEST_P over BackendKind; SQLite-file
// specifics (corruption of the file, file modes, WAL) stay in SQLite-only tests.
#include <gtest/gtest.h>

#include <memory>
#include <string>
#include <string_view>

#include "storage/store_url.hpp"
#include "test_util.hpp"
#include "tests/support/postgres_server.hpp"

namespace safetymap::storage::test {

using ::safetymap::test::PostgresServer;
using ::safetymap::test::shared_postgres;

enum class BackendKind { kSqlite, kPostgres };

class BackendDatabase {
 public:
  virtual ~BackendDatabase() = default;
  /// The --db value of this test's database.
  virtual std::string spec() const = 0;
  /// How errors name the database: "open <where>: ...".
  virtual std::string where() const = 0;
  virtual void execute(const std::string& sql) const = 0;
  virtual std::int64_t query_int(const std::string& sql) const = 0;
  /// A bytea/blob literal of these bytes in the backend's SQL dialect.
  virtual std::string blob_literal(std::string_view bytes) const = 0;

  /// A new database with this one's content (nothing may be connected to this one).
  virtual std::unique_ptr<BackendDatabase> copy() const = 0;
  virtual BackendKind kind() const = 0;

  std::unique_ptr<Store> open(StoreOptions options = {}) const {
    return open_store(spec(), std::move(options)).store;
  }
};

inline std::string hex_of(std::string_view bytes) {
  static constexpr char kDigits[] = "0123456789abcdef";
  std::string hex;
  for (const char c : bytes) {
    hex.push_back(kDigits[static_cast<unsigned char>(c) >> 4]);
    hex.push_back(kDigits[static_cast<unsigned char>(c) & 15]);
  }
  return hex;
}

class SqliteDatabase final : public BackendDatabase {
 public:
  std::string spec() const override { return path_; }
  std::string where() const override { return path_; }
  void execute(const std::string& sql) const override {
    Database db = raw_connection(path_, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE);
    db.execute(sql, "test SQL");
  }
  std::int64_t query_int(const std::string& sql) const override {
    return test::query_int(path_, sql);
  }
  std::string blob_literal(std::string_view bytes) const override {
    return "X'" + hex_of(bytes) + "'";
  }
  std::unique_ptr<BackendDatabase> copy() const override {
    auto copied = std::make_unique<SqliteDatabase>();
    std::filesystem::copy_file(path_, copied->path_);
    return copied;
  }
  BackendKind kind() const override { return BackendKind::kSqlite; }

 private:
  TempDir dir_;
  std::string path_ = dir_.file("store.db");
};

class PostgresDatabase final : public BackendDatabase {
 public:
  std::string spec() const override { return server_.dsn(name_); }
  std::string where() const override {
    return "PostgreSQL host " + server_.socket_dir() + " port " +
           std::to_string(PostgresServer::kPort) + " dbname " + name_;
  }
  void execute(const std::string& sql) const override { server_.execute(name_, sql); }
  std::int64_t query_int(const std::string& sql) const override {
    return server_.query_int(name_, sql);
  }
  std::string blob_literal(std::string_view bytes) const override {
    return "'\\x" + hex_of(bytes) + "'::bytea";
  }
  std::unique_ptr<BackendDatabase> copy() const override {
    return std::unique_ptr<PostgresDatabase>(new PostgresDatabase(server_.create_database(name_)));
  }
  BackendKind kind() const override { return BackendKind::kPostgres; }

  PostgresDatabase() = default;

 private:
  explicit PostgresDatabase(std::string name) : name_(std::move(name)) {}
  PostgresServer& server_ = shared_postgres();
  std::string name_ = server_.create_database();
};

inline std::unique_ptr<BackendDatabase> make_database(BackendKind kind) {
  if (kind == BackendKind::kSqlite) return std::make_unique<SqliteDatabase>();
  return std::make_unique<PostgresDatabase>();
}

inline std::string backend_name(const ::testing::TestParamInfo<BackendKind>& info) {
  return info.param == BackendKind::kSqlite ? "Sqlite" : "Postgres";
}

/// Base of the parametrised suites: a fresh database of the backend under test.
class BackendTest : public ::testing::TestWithParam<BackendKind> {
 protected:
  std::unique_ptr<BackendDatabase> db_ = make_database(GetParam());
};

#define SAFETYMAP_ON_EVERY_BACKEND(Suite)                                                         \
  INSTANTIATE_TEST_SUITE_P(Backends, Suite,                                                       \
                           ::testing::Values(::safetymap::storage::test::BackendKind::kSqlite,    \
                                             ::safetymap::storage::test::BackendKind::kPostgres), \
                           ::safetymap::storage::test::backend_name)

}  // namespace safetymap::storage::test
