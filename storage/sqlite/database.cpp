#include "storage/sqlite/database.hpp"

#include <algorithm>
#include <limits>
#include <memory>
#include <utility>

namespace safetymap::storage {

ErrorKind classify_sqlite_code(int code) {
  switch (code) {
    case SQLITE_CONSTRAINT_UNIQUE:
    case SQLITE_CONSTRAINT_PRIMARYKEY:
      return ErrorKind::kAlreadyExists;
    default:
      break;
  }
  switch (code & 0xff) {  // the primary result code
    case SQLITE_BUSY:
    case SQLITE_LOCKED:
      return ErrorKind::kBusy;
    case SQLITE_FULL:
      return ErrorKind::kFull;
    case SQLITE_READONLY:
    case SQLITE_PERM:
      return ErrorKind::kReadOnly;
    case SQLITE_IOERR:
    case SQLITE_CANTOPEN:
    case SQLITE_PROTOCOL:
    case SQLITE_NOLFS:
      return ErrorKind::kIo;
    case SQLITE_CORRUPT:
    case SQLITE_NOTADB:
      return ErrorKind::kCorrupt;
    case SQLITE_CONSTRAINT:
    case SQLITE_TOOBIG:
    case SQLITE_MISMATCH:
    case SQLITE_RANGE:
      return ErrorKind::kInvalidArgument;
    default:
      return ErrorKind::kInternal;
  }
}

void throw_sqlite_error(sqlite3* db, int rc, std::string_view operation) {
  // sqlite3_errmsg describes the most recent failure on db, which is the one being reported.
  const char* detail = db != nullptr ? sqlite3_errmsg(db) : sqlite3_errstr(rc);
  std::string message(operation);
  message += ": ";
  message += detail;
  throw SqliteError(rc, message);
}

void rethrow_with_message(const StorageError& error, const std::string& message) {
  if (const auto* sqlite = dynamic_cast<const SqliteError*>(&error)) {
    throw SqliteError(sqlite->extended_code(), message);
  }
  throw StorageError(error.kind(), message);
}

// ---------------------------------------------------------------------------------------------
// Database

Database::Database(const std::string& path, int flags, std::size_t statement_cache)
    : path_(path), statement_cache_(statement_cache) {
  sqlite3* db = nullptr;
  const int rc = sqlite3_open_v2(path.c_str(), &db, flags, nullptr);
  if (rc != SQLITE_OK) {
    // On failure SQLite may still hand out a handle that only carries the error message.
    std::string detail = db != nullptr ? sqlite3_errmsg(db) : sqlite3_errstr(rc);
    const int code = db != nullptr ? sqlite3_extended_errcode(db) : rc;
    sqlite3_close(db);
    throw SqliteError(code, "open " + path + ": " + detail);
  }
  db_ = db;
  sqlite3_extended_result_codes(db_, 1);
}

Database::~Database() {
  // Every Statement ends before its Database goes away, so close cannot be busy once the cached
  // statements are finalized.
  finalize_cache();
  if (db_ != nullptr) sqlite3_close(db_);
}

Database::Database(Database&& other) noexcept
    : db_(std::exchange(other.db_, nullptr)),
      path_(std::move(other.path_)),
      statement_cache_(other.statement_cache_),
      cache_(std::move(other.cache_)),
      prepared_(other.prepared_) {
  other.cache_.clear();
}

Database& Database::operator=(Database&& other) noexcept {
  if (this != &other) {
    finalize_cache();
    if (db_ != nullptr) sqlite3_close(db_);
    db_ = std::exchange(other.db_, nullptr);
    path_ = std::move(other.path_);
    statement_cache_ = other.statement_cache_;
    cache_ = std::move(other.cache_);
    other.cache_.clear();
    prepared_ = other.prepared_;
  }
  return *this;
}

void Database::finalize_cache() noexcept {
  for (auto& [sql, cached] : cache_) sqlite3_finalize(cached.stmt);
  cache_.clear();
}

bool Database::read_only() const {
  return sqlite3_db_readonly(db_, "main") == 1;
}

bool Database::in_transaction() const {
  return sqlite3_get_autocommit(db_) == 0;
}

void Database::set_busy_timeout(std::chrono::milliseconds timeout) {
  const auto ms = std::min<std::int64_t>(timeout.count(), std::numeric_limits<int>::max());
  const int rc = sqlite3_busy_timeout(db_, static_cast<int>(ms));
  if (rc != SQLITE_OK) throw_sqlite_error(db_, rc, "set busy timeout");
}

void Database::execute(std::string_view sql, std::string_view operation) {
  // Prepare and run one statement at a time; `tail` points at the rest of the script.
  const char* cursor = sql.data();
  const char* const end = sql.data() + sql.size();
  while (cursor < end) {
    sqlite3_stmt* raw = nullptr;
    const char* tail = nullptr;
    int rc = sqlite3_prepare_v2(db_, cursor, static_cast<int>(end - cursor), &raw, &tail);
    if (rc != SQLITE_OK) throw_sqlite_error(db_, rc, operation);
    ++prepared_;
    cursor = tail;
    if (raw == nullptr) continue;  // whitespace or a comment
    // Finalized on scope exit, i.e. after an error message has been captured.
    std::unique_ptr<sqlite3_stmt, int (*)(sqlite3_stmt*)> stmt(raw, sqlite3_finalize);
    while ((rc = sqlite3_step(stmt.get())) == SQLITE_ROW) {
    }
    if (rc != SQLITE_DONE) throw_sqlite_error(db_, rc, operation);
  }
}

std::string Database::query_text(std::string_view sql, std::string_view operation) {
  Statement statement(*this, sql, operation);
  return statement.step() ? statement.column_text(0) : std::string();
}

std::int64_t Database::last_insert_rowid() const {
  return sqlite3_last_insert_rowid(db_);
}

std::int64_t Database::changes() const {
  return sqlite3_changes64(db_);
}

// ---------------------------------------------------------------------------------------------
// Statement

Statement::Statement(Database& db, std::string_view sql, std::string_view operation)
    : db_(db.handle()), operation_(operation) {
  auto cached = db.cache_.find(std::string(sql));
  if (cached != db.cache_.end() && !cached->second.in_use) {
    stmt_ = cached->second.stmt;
    cached->second.in_use = true;
    borrowed_ = &cached->second.in_use;
    return;
  }
  const char* tail = nullptr;
  const int rc = sqlite3_prepare_v2(db_, sql.data(), static_cast<int>(sql.size()), &stmt_, &tail);
  if (rc != SQLITE_OK) throw_sqlite_error(db_, rc, operation_);
  ++db.prepared_;
  if (stmt_ == nullptr) {
    throw SqliteError(SQLITE_MISUSE, operation_ + ": empty SQL statement");
  }
  if (cached == db.cache_.end() && db.cache_.size() < db.statement_cache_) {
    auto [entry, inserted] =
        db.cache_.emplace(std::string(sql), Database::CachedStatement{stmt_, true});
    borrowed_ = &entry->second.in_use;
  }
}

Statement::~Statement() {
  if (stmt_ == nullptr) return;
  if (borrowed_ != nullptr) {  // back to the cache, ready for the next use
    sqlite3_reset(stmt_);
    sqlite3_clear_bindings(stmt_);
    *borrowed_ = false;
  } else {
    sqlite3_finalize(stmt_);
  }
}

Statement::Statement(Statement&& other) noexcept
    : db_(other.db_),
      stmt_(std::exchange(other.stmt_, nullptr)),
      borrowed_(std::exchange(other.borrowed_, nullptr)),
      operation_(std::move(other.operation_)) {}

int Statement::parameter_index(std::string_view name) const {
  const int index = sqlite3_bind_parameter_index(stmt_, std::string(name).c_str());
  if (index == 0) {
    throw SqliteError(SQLITE_RANGE, operation_ + ": no SQL parameter named " + std::string(name));
  }
  return index;
}

void Statement::check_bind(int rc, int index) {
  if (rc != SQLITE_OK) {
    throw_sqlite_error(db_, rc, operation_ + ": bind parameter " + std::to_string(index));
  }
}

Statement& Statement::bind(int index, std::int64_t value) {
  check_bind(sqlite3_bind_int64(stmt_, index, value), index);
  return *this;
}

Statement& Statement::bind(int index, double value) {
  check_bind(sqlite3_bind_double(stmt_, index, value), index);
  return *this;
}

Statement& Statement::bind(int index, std::string_view text) {
  check_bind(
      sqlite3_bind_text64(stmt_, index, text.data(), text.size(), SQLITE_TRANSIENT, SQLITE_UTF8),
      index);
  return *this;
}

Statement& Statement::bind_blob(int index, std::string_view bytes) {
  // A zero-length blob must still be a blob, not NULL: pass a non-null pointer.
  const char* data = bytes.empty() ? "" : bytes.data();
  check_bind(sqlite3_bind_blob64(stmt_, index, data, bytes.size(), SQLITE_STATIC), index);
  return *this;
}

Statement& Statement::bind_null(int index) {
  check_bind(sqlite3_bind_null(stmt_, index), index);
  return *this;
}

bool Statement::step() {
  const int rc = sqlite3_step(stmt_);
  if (rc == SQLITE_ROW) return true;
  if (rc == SQLITE_DONE) return false;
  throw_sqlite_error(db_, rc, operation_);
}

void Statement::run() {
  while (step()) {
  }
}

void Statement::reset() {
  // sqlite3_reset repeats the last step's error code; that error was already reported.
  sqlite3_reset(stmt_);
  sqlite3_clear_bindings(stmt_);
}

int Statement::column_count() const {
  return sqlite3_column_count(stmt_);
}

bool Statement::column_is_null(int column) const {
  return sqlite3_column_type(stmt_, column) == SQLITE_NULL;
}

std::int64_t Statement::column_int64(int column) const {
  return sqlite3_column_int64(stmt_, column);
}

double Statement::column_double(int column) const {
  return sqlite3_column_double(stmt_, column);
}

std::string Statement::column_text(int column) const {
  const auto* text = reinterpret_cast<const char*>(sqlite3_column_text(stmt_, column));
  const int size = sqlite3_column_bytes(stmt_, column);  // after the pointer, per the SQLite docs
  return text == nullptr ? std::string() : std::string(text, static_cast<std::size_t>(size));
}

std::string Statement::column_blob(int column) const {
  const auto* data = static_cast<const char*>(sqlite3_column_blob(stmt_, column));
  const int size = sqlite3_column_bytes(stmt_, column);
  return data == nullptr ? std::string() : std::string(data, static_cast<std::size_t>(size));
}

// ---------------------------------------------------------------------------------------------
// Transaction

Transaction::Transaction(Database& db, Mode mode, std::string_view operation)
    : db_(db), operation_(operation) {
  db_.execute(mode == Mode::kImmediate ? "BEGIN IMMEDIATE" : "BEGIN DEFERRED",
              operation_ + ": begin transaction");
}

Transaction::~Transaction() {
  // SQLite may already have rolled back by itself (e.g. after SQLITE_FULL). A destructor must not
  // throw, and a failed ROLLBACK leaves nothing to undo, so its result is ignored.
  if (!done_ && db_.in_transaction()) {
    sqlite3_exec(db_.handle(), "ROLLBACK", nullptr, nullptr, nullptr);
  }
}

void Transaction::commit() {
  db_.execute("COMMIT", operation_ + ": commit");
  done_ = true;
}

}  // namespace safetymap::storage
