#pragma once
// Which store a `--db` value names, and opening it: the one parser of --db for safetymapd and
// every CLI command.
//   FILE, sqlite:FILE                        SQLite (":memory:" for a throwaway store)
//   postgresql://..., postgres://...          PostgreSQL, a libpq URI
//   host=... dbname=... (keyword=value ...)   PostgreSQL, a libpq keyword string
// A file whose name starts like "word=" is given as sqlite:FILE.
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

enum class Backend { kSqlite, kPostgres };

struct StoreLocation {
  Backend backend = Backend::kSqlite;
  std::string target;   // the file path, or the DSN exactly as given (with any password)
  std::string display;  // for logs and errors: the path, or the DSN with its password as ***
};

/// Parses a --db value; throws kInvalidArgument naming `flag` for an empty one.
StoreLocation parse_store_location(std::string_view spec, std::string_view flag = "--db");

/// The DSN (URI or keyword string) with the value of any password replaced by "***".
std::string redact_dsn(std::string_view dsn);

/// The password in a --db-password-file: its first line, without the line end. Refuses an
/// empty one.
std::string read_password_file(const std::string& path);

struct StoreOptions {
  bool read_only = false;
  /// How long a write waits for another writer before kBusy.
  std::chrono::milliseconds busy_timeout{5000};
  /// Upper bound on pooled connections: SQLite's readers, PostgreSQL's connections.
  std::size_t max_connections = 8;
  /// PostgreSQL only: statements each connection keeps prepared (0: none).
  std::size_t postgres_prepared_statements = 64;
  /// PostgreSQL only: the password (from --db-password-file); empty: libpq's own sources.
  std::string password;
  /// PostgreSQL only: the bound of each wait without a DatabaseDeadline, and who hears of stalls
  /// (PostgresStoreOptions).
  std::chrono::milliseconds timeout{30000};
  StallObserver on_stall;
  /// SQLite only: the size limit and how errors name it (PostgreSQL refuses a limit).
  std::int64_t max_size_bytes = 0;
  std::string max_size_name = "max_size_bytes";
  /// TEST ONLY: see SqliteStoreOptions.
  std::function<void(std::size_t blobs_inserted)> test_after_blob_insert;
  std::function<void(std::string_view step)> test_after_write;
};

struct OpenedStore {
  std::unique_ptr<Store> store;
  StoreLocation location;
  bool created = false;  // the database was new: no file, or an empty PostgreSQL database
};

/// Opens (creating and migrating if needed) the store a --db value names.
OpenedStore open_store(std::string_view spec, StoreOptions options);

}  // namespace safetymap::storage
