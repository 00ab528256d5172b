#include "storage/postgres/connection.hpp"

#include <spdlog/spdlog.h>

#include <poll.h>

#include <algorithm>
#include <bit>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <optional>

#include "storage/deadline.hpp"

namespace safetymap::storage::pg {
namespace {

using Clock = std::chrono::steady_clock;

// Type OIDs of the parameters this layer sends (pg_type.dat).
constexpr Oid kBoolOid = 16;
constexpr Oid kByteaOid = 17;
constexpr Oid kInt8Oid = 20;
constexpr Oid kTextOid = 25;
constexpr Oid kFloat8Oid = 701;
constexpr int kBinary = 1;

std::string big_endian(std::uint64_t bits) {
  std::string out(8, '\0');
  for (int i = 0; i < 8; ++i) out[i] = static_cast<char>((bits >> (56 - 8 * i)) & 0xff);
  return out;
}

std::uint64_t from_big_endian(const char* bytes, int length) {
  std::uint64_t bits = 0;
  for (int i = 0; i < length; ++i) bits = (bits << 8) | static_cast<unsigned char>(bytes[i]);
  return bits;
}

// libpq messages end in a newline and may span lines; errors here are one line.
std::string one_line(std::string_view text) {
  std::string out;
  for (const char c : text) {
    if (c == '\n' || c == '\t' || c == '\r') {
      if (!out.empty() && out.back() != ' ') out.push_back(' ');
    } else {
      out.push_back(c);
    }
  }
  while (!out.empty() && out.back() == ' ') out.pop_back();
  return out;
}

// Replaces every occurrence of a secret by "***".
std::string scrub(std::string text, const std::vector<std::string>& secrets) {
  for (const std::string& secret : secrets) {
    if (secret.empty()) continue;
    for (std::size_t at = text.find(secret); at != std::string::npos;
         at = text.find(secret, at + 3)) {
      text.replace(at, secret.size(), "***");
    }
  }
  return text;
}

// libpq quotes pieces of a malformed connection string in its message, and such a piece may be
// a password: the quoted parts are left out.
std::string without_quoted_parts(std::string_view text) {
  std::string out;
  bool quoted = false;
  for (const char c : text) {
    if (c == '"') {
      out += quoted ? "\"" : "\"...";
      quoted = !quoted;
    } else if (!quoted) {
      out.push_back(c);
    }
  }
  return out;
}

std::string describe(PGconn* conn) {
  if (conn == nullptr) return "PostgreSQL";
  const auto value = [](const char* text) { return text != nullptr && *text ? text : "(default)"; };
  return std::string("PostgreSQL host ") + value(PQhost(conn)) + " port " + value(PQport(conn)) +
         " dbname " + value(PQdb(conn));
}

}  // namespace

ErrorKind classify_sqlstate(std::string_view state) {
  if (state == "23505") return ErrorKind::kAlreadyExists;
  if (state == "55P03" || state == "40001" || state == "40P01" || state == "57014" ||
      state == "53300") {
    return ErrorKind::kBusy;  // lock timeout, serialization, deadlock, timeout, connection limit
  }
  if (state == "25006" || state == "42501") return ErrorKind::kReadOnly;
  if (state == "XX001" || state == "XX002") return ErrorKind::kCorrupt;
  const std::string_view family = state.substr(0, 2);
  if (family == "22" || family == "23") return ErrorKind::kInvalidArgument;
  if (family == "53") return ErrorKind::kFull;
  if (family == "08" || family == "58" || family == "57") return ErrorKind::kIo;
  return ErrorKind::kInternal;
}

// ---------------------------------------------------------------------------------------------
// Params

Params& Params::push(Oid type, std::string bytes, bool null) {
  values_.push_back(std::move(bytes));
  nulls_.push_back(null);
  types_.push_back(type);
  lengths_.push_back(static_cast<int>(values_.back().size()));
  formats_.push_back(kBinary);
  return *this;
}

Params& Params::add(std::int64_t value) {
  return push(kInt8Oid, big_endian(static_cast<std::uint64_t>(value)));
}

Params& Params::add(double value) {
  if (std::isnan(value)) return push(kFloat8Oid, "", true);
  return push(kFloat8Oid, big_endian(std::bit_cast<std::uint64_t>(value)));
}

Params& Params::add(std::string_view text) {
  return push(kTextOid, std::string(text));
}

Params& Params::add_bytea(std::string_view bytes) {
  return push(kByteaOid, std::string(bytes));
}

Params& Params::add_null() {
  return push(kTextOid, "", true);
}

std::vector<const char*> Params::pointers() const {
  std::vector<const char*> out;
  out.reserve(values_.size());
  for (std::size_t i = 0; i < values_.size(); ++i) {
    out.push_back(nulls_[i] ? nullptr : values_[i].data());
  }
  return out;
}

// ---------------------------------------------------------------------------------------------
// Result

bool Result::is_null(int row, int column) const {
  return PQgetisnull(result_.get(), row, column) != 0;
}

std::int64_t Result::int64(int row, int column) const {
  const int length = PQgetlength(result_.get(), row, column);
  if (length != 2 && length != 4 && length != 8) {
    throw StorageError(ErrorKind::kInternal, "column " + std::to_string(column) +
                                                 " is not an integer (" + std::to_string(length) +
                                                 " bytes)");
  }
  const std::uint64_t bits = from_big_endian(PQgetvalue(result_.get(), row, column), length);
  const int shift = 64 - 8 * length;  // sign-extend int2 and int4
  return static_cast<std::int64_t>(bits << shift) >> shift;
}

double Result::real(int row, int column) const {
  if (is_null(row, column)) return std::nan("");
  if (PQftype(result_.get(), column) != kFloat8Oid) {
    throw StorageError(ErrorKind::kInternal,
                       "column " + std::to_string(column) + " is not double precision");
  }
  return std::bit_cast<double>(from_big_endian(PQgetvalue(result_.get(), row, column), 8));
}

std::string Result::bytes(int row, int column) const {
  return std::string(PQgetvalue(result_.get(), row, column),
                     static_cast<std::size_t>(PQgetlength(result_.get(), row, column)));
}

bool Result::boolean(int row, int column) const {
  if (PQftype(result_.get(), column) != kBoolOid) return int64(row, column) != 0;
  return *PQgetvalue(result_.get(), row, column) != 0;
}

std::int64_t Result::changed_rows() const {
  const char* text = PQcmdTuples(result_.get());
  return text != nullptr && *text ? std::stoll(text) : 0;
}

// ---------------------------------------------------------------------------------------------
// Connection

Connection::Connection(const ConnectionTarget& target)
    : timeout_(target.timeout), statement_cache_(target.statement_cache) {
  char* parse_error = nullptr;
  PQconninfoOption* parsed = PQconninfoParse(target.dsn.c_str(), &parse_error);
  std::vector<std::string> secrets = {target.password};
  if (parsed == nullptr) {
    std::string detail = parse_error != nullptr ? one_line(parse_error) : "out of memory";
    PQfreemem(parse_error);
    throw StorageError(ErrorKind::kInvalidArgument,
                       "PostgreSQL connection string: " + without_quoted_parts(detail));
  }
  std::chrono::milliseconds connect_timeout = kConnectTimeout;
  for (PQconninfoOption* option = parsed; option->keyword != nullptr; ++option) {
    if (option->val == nullptr) continue;
    if (std::strcmp(option->keyword, "password") == 0) secrets.emplace_back(option->val);
    if (std::strcmp(option->keyword, "connect_timeout") == 0) {
      const int seconds = std::atoi(option->val);  // as libpq reads it; <= 0: no limit of its own
      if (seconds > 0) connect_timeout = std::chrono::seconds(std::max(seconds, 2));
    }
  }
  PQconninfoFree(parsed);

  // Before dbname, which expands the DSN: what the DSN sets overrides these.
  const std::string connect_seconds =
      std::to_string(std::chrono::duration_cast<std::chrono::seconds>(connect_timeout).count());
  std::vector<const char*> keywords = {"connect_timeout"};
  std::vector<const char*> values = {connect_seconds.c_str()};
  for (const auto& [keyword, value] : kKeepaliveKeywords) {
    keywords.push_back(keyword);
    values.push_back(value);
  }
  for (const char* keyword : {"dbname", "fallback_application_name", "client_encoding"})
    keywords.push_back(keyword);
  for (const char* value : {target.dsn.c_str(), "safetymapd", "UTF8"}) values.push_back(value);
  if (!target.password.empty()) {
    keywords.push_back("password");
    values.push_back(target.password.c_str());
  }
  keywords.push_back(nullptr);
  values.push_back(nullptr);
  const Clock::time_point started = Clock::now();
  const Clock::time_point deadline = std::min(this->deadline(), started + connect_timeout);
  conn_.reset(PQconnectStartParams(keywords.data(), values.data(), /*expand_dbname=*/1));
  if (conn_ != nullptr) {
    // Server notices (e.g. "terminating connection") go to the debug log, not to stderr.
    PQsetNoticeProcessor(
        conn_.get(),
        [](void*, const char* message) { spdlog::debug("PostgreSQL: {}", one_line(message)); },
        nullptr);
  }
  description_ = describe(conn_.get());
  const auto refused = [&] {
    const std::string detail =
        conn_ != nullptr ? scrub(one_line(PQerrorMessage(conn_.get())), secrets) : "out of memory";
    throw StorageError(ErrorKind::kIo, "cannot connect to " + description_ + ": " + detail);
  };
  if (conn_ == nullptr || PQstatus(conn_.get()) == CONNECTION_BAD) refused();
  // The socket may change between polls (several hosts, SSL retries): PQsocket each time.
  for (PostgresPollingStatusType polled = PGRES_POLLING_WRITING; polled != PGRES_POLLING_OK;
       polled = PQconnectPoll(conn_.get())) {
    if (polled == PGRES_POLLING_FAILED) refused();
    description_ = describe(conn_.get());  // the host being tried
    wait_for(polled == PGRES_POLLING_READING ? POLLIN : POLLOUT, deadline, started, "connect");
  }
  description_ = describe(conn_.get());
  if (PQsetnonblocking(conn_.get(), 1) != 0) refused();
}

bool Connection::usable() const {
  return conn_ != nullptr && !broken_ && PQstatus(conn_.get()) == CONNECTION_OK;
}

bool Connection::healthy() const {
  return usable() && PQtransactionStatus(conn_.get()) == PQTRANS_IDLE;
}

Clock::time_point Connection::deadline() const {
  return DatabaseDeadline::current().value_or(Clock::now() + timeout_);
}

void Connection::fail(PGresult* result, std::string_view operation) {
  // Copied: the field lives in `result`, which is freed below.
  const char* field = result != nullptr ? PQresultErrorField(result, PG_DIAG_SQLSTATE) : nullptr;
  const std::optional<std::string> state =
      field != nullptr ? std::optional<std::string>(field) : std::nullopt;
  std::string detail =
      one_line(result != nullptr ? PQresultErrorMessage(result) : PQerrorMessage(conn_.get()));
  if (detail.starts_with("ERROR:")) detail.erase(0, detail.find_first_not_of(' ', 6));
  PQclear(result);
  // Without a SQLSTATE the error is libpq's own: the connection broke (the server went away).
  if (!state || PQstatus(conn_.get()) != CONNECTION_OK) {
    broken_ = true;
    throw StorageError(ErrorKind::kIo, std::string(operation) + ": lost the connection to " +
                                           description_ + (detail.empty() ? "" : ": " + detail));
  }
  throw StorageError(classify_sqlstate(*state), std::string(operation) + ": " + detail);
}

void Connection::wait_for(short events, Clock::time_point deadline, Clock::time_point sent,
                          std::string_view operation) {
  while (true) {
    const Clock::time_point now = Clock::now();
    if (now >= deadline) {
      broken_ = true;  // what was sent may still run, or never have arrived: not reused
      const auto silence = std::chrono::duration_cast<std::chrono::milliseconds>(now - sent);
      char waited[32];
      std::snprintf(waited, sizeof waited, "%.2f", silence.count() / 1000.0);
      throw Stalled(std::string(operation) + ": no answer from " + description_ + " within " +
                        waited + " s; the database is stalled or unreachable",
                    silence);
    }
    pollfd socket{PQsocket(conn_.get()), events, 0};
    if (socket.fd < 0) return;  // libpq reports the broken connection
    const auto left = std::chrono::ceil<std::chrono::milliseconds>(deadline - now).count();
    const int ready = ::poll(&socket, 1, static_cast<int>(std::min<long long>(left, 60'000)));
    if (ready > 0 || (ready < 0 && errno != EINTR)) return;  // ready, or an error libpq reports
  }
}

PGresult* Connection::exchange(std::string_view operation, Clock::time_point deadline) {
  const Clock::time_point sent = Clock::now();
  // A large statement (a blob) is sent as the server takes it (non-blocking mode).
  while (true) {
    const int flushed = PQflush(conn_.get());
    if (flushed == 0) break;
    if (flushed < 0) fail(nullptr, operation);
    wait_for(POLLIN | POLLOUT, deadline, sent, operation);
    if (PQconsumeInput(conn_.get()) == 0) fail(nullptr, operation);
  }
  // Every result until the end, keeping the last one or the first failure.
  PGresult* kept = nullptr;
  bool kept_failure = false;
  while (true) {
    while (PQisBusy(conn_.get()) != 0) {
      try {
        wait_for(POLLIN, deadline, sent, operation);
      } catch (...) {
        PQclear(kept);
        throw;
      }
      if (PQconsumeInput(conn_.get()) == 0) {
        PQclear(kept);
        fail(nullptr, operation);
      }
    }
    PGresult* result = PQgetResult(conn_.get());
    if (result == nullptr) break;
    const ExecStatusType status = PQresultStatus(result);
    const bool failed = status != PGRES_COMMAND_OK && status != PGRES_TUPLES_OK;
    if (kept_failure) {
      PQclear(result);
    } else {
      PQclear(kept);
      kept = result;
      kept_failure = failed;
    }
  }
  if (kept == nullptr || kept_failure) fail(kept, operation);
  return kept;
}

void Connection::check_sendable(Clock::time_point deadline, std::string_view operation) const {
  if (broken_) {
    throw StorageError(ErrorKind::kIo, std::string(operation) + ": lost the connection to " +
                                           description_ + " (it missed a deadline or broke)");
  }
  if (Clock::now() >= deadline) {  // nothing sent: the connection stays usable
    throw StorageError(ErrorKind::kIo, std::string(operation) + ": no time left to ask " +
                                           description_ + " (the call's deadline has passed)");
  }
}

void Connection::execute(std::string_view sql, std::string_view operation) {
  const Clock::time_point deadline = this->deadline();
  check_sendable(deadline, operation);
  if (PQsendQuery(conn_.get(), std::string(sql).c_str()) == 0) fail(nullptr, operation);
  PQclear(exchange(operation, deadline));
}

const std::string* Connection::prepared_name(std::string_view sql, const Params& params,
                                             std::string_view operation,
                                             Clock::time_point deadline) {
  // The types are part of the key: a statement is prepared with its parameters' types.
  std::string key = std::to_string(params.size()) + ":";
  if (params.size() > 0) {
    key.append(reinterpret_cast<const char*>(params.types()),
               static_cast<std::size_t>(params.size()) * sizeof(Oid));
  }
  key.append(sql);
  if (const auto found = prepared_.find(key); found != prepared_.end()) return &found->second;
  if (prepared_.size() >= statement_cache_) return nullptr;
  std::string name = "safetymap_" + std::to_string(prepared_.size());
  if (PQsendPrepare(conn_.get(), name.c_str(), std::string(sql).c_str(), params.size(),
                    params.types()) == 0) {
    fail(nullptr, operation);
  }
  PQclear(exchange(operation, deadline));
  ++prepared_count_;
  return &prepared_.emplace(std::move(key), std::move(name)).first->second;
}

Result Connection::query(std::string_view sql, const Params& params, std::string_view operation) {
  const Clock::time_point deadline = this->deadline();
  check_sendable(deadline, operation);
  const std::vector<const char*> values = params.pointers();
  const std::string* prepared = prepared_name(sql, params, operation, deadline);
  check_sendable(deadline, operation);  // preparing may have used the time left
  const int sent =
      prepared != nullptr
          ? PQsendQueryPrepared(conn_.get(), prepared->c_str(), params.size(), values.data(),
                                params.lengths(), params.formats(), kBinary)
          : PQsendQueryParams(conn_.get(), std::string(sql).c_str(), params.size(), params.types(),
                              values.data(), params.lengths(), params.formats(), kBinary);
  if (sent == 0) fail(nullptr, operation);
  return Result(exchange(operation, deadline));
}

// ---------------------------------------------------------------------------------------------
// Transaction

Transaction::Transaction(Connection& connection, std::string_view mode, std::string_view operation)
    : connection_(connection), operation_(operation) {
  // The server stops a statement a little before the client gives up on it, so that a slow
  // but live server answers (57014, kBusy) rather than leaving the connection to be dropped.
  constexpr auto kServerMargin = std::chrono::milliseconds(100);
  constexpr long long kMaxTimeoutMs = 2147483647;  // statement_timeout's largest value
  const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
      connection_.deadline() - Clock::now() - kServerMargin);
  connection_.execute("BEGIN " + std::string(mode) + "; SET LOCAL statement_timeout = " +
                          std::to_string(std::clamp<long long>(left.count(), 1, kMaxTimeoutMs)),
                      operation_ + ": begin");
}

Transaction::~Transaction() {
  if (done_ || !connection_.usable()) return;  // a lost connection was rolled back already
  try {
    connection_.execute("ROLLBACK", operation_ + ": roll back");
  } catch (const StorageError&) {
    // The connection is broken now and is dropped, which ends the transaction.
  }
}

void Transaction::commit() {
  connection_.execute("COMMIT", operation_ + ": commit");
  done_ = true;
}

}  // namespace safetymap::storage::pg
