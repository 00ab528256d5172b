#include "storage/postgres.hpp"

#include <spdlog/spdlog.h>

#include <bit>
#include <cmath>
#include <cstring>
#include <optional>

namespace safetymap::storage::pg {
namespace {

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
    throw StorageError(ErrorKind::kInternal, 0,
                       "column " + std::to_string(column) + " is not an integer (" +
                           std::to_string(length) + " bytes)");
  }
  const std::uint64_t bits = from_big_endian(PQgetvalue(result_.get(), row, column), length);
  const int shift = 64 - 8 * length;  // sign-extend int2 and int4
  return static_cast<std::int64_t>(bits << shift) >> shift;
}

double Result::real(int row, int column) const {
  if (is_null(row, column)) return std::nan("");
  if (PQftype(result_.get(), column) != kFloat8Oid) {
    throw StorageError(ErrorKind::kInternal, 0,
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

Connection::Connection(const ConnectionTarget& target) {
  char* parse_error = nullptr;
  PQconninfoOption* parsed = PQconninfoParse(target.dsn.c_str(), &parse_error);
  std::vector<std::string> secrets = {target.password};
  if (parsed == nullptr) {
    std::string detail = parse_error != nullptr ? one_line(parse_error) : "out of memory";
    PQfreemem(parse_error);
    throw StorageError(ErrorKind::kInvalidArgument, 0,
                       "PostgreSQL connection string: " + without_quoted_parts(detail));
  }
  for (PQconninfoOption* option = parsed; option->keyword != nullptr; ++option) {
    if (std::strcmp(option->keyword, "password") == 0 && option->val != nullptr) {
      secrets.emplace_back(option->val);
    }
  }
  PQconninfoFree(parsed);

  std::vector<const char*> keywords = {"dbname", "fallback_application_name", "client_encoding"};
  std::vector<const char*> values = {target.dsn.c_str(), "safetymapd", "UTF8"};
  if (!target.password.empty()) {
    keywords.push_back("password");
    values.push_back(target.password.c_str());
  }
  keywords.push_back(nullptr);
  values.push_back(nullptr);
  conn_.reset(PQconnectdbParams(keywords.data(), values.data(), /*expand_dbname=*/1));
  if (conn_ != nullptr) {
    // Server notices (e.g. "terminating connection") go to the debug log, not to stderr.
    PQsetNoticeProcessor(
        conn_.get(),
        [](void*, const char* message) { spdlog::debug("PostgreSQL: {}", one_line(message)); },
        nullptr);
  }
  description_ = describe(conn_.get());
  if (conn_ == nullptr || PQstatus(conn_.get()) != CONNECTION_OK) {
    const std::string detail =
        conn_ != nullptr ? scrub(one_line(PQerrorMessage(conn_.get())), secrets) : "out of memory";
    throw StorageError(ErrorKind::kIo, 0, "cannot connect to " + description_ + ": " + detail);
  }
}

bool Connection::healthy() const {
  return conn_ != nullptr && !broken_ && PQstatus(conn_.get()) == CONNECTION_OK &&
         PQtransactionStatus(conn_.get()) == PQTRANS_IDLE;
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
    throw StorageError(ErrorKind::kIo, 0,
                       std::string(operation) + ": lost the connection to " + description_ +
                           (detail.empty() ? "" : ": " + detail));
  }
  throw StorageError(classify_sqlstate(*state), 0, std::string(operation) + ": " + detail);
}

void Connection::execute(std::string_view sql, std::string_view operation) {
  PGresult* result = PQexec(conn_.get(), std::string(sql).c_str());
  const ExecStatusType status = result != nullptr ? PQresultStatus(result) : PGRES_FATAL_ERROR;
  if (status != PGRES_COMMAND_OK && status != PGRES_TUPLES_OK) fail(result, operation);
  PQclear(result);
}

Result Connection::query(std::string_view sql, const Params& params, std::string_view operation) {
  const std::vector<const char*> values = params.pointers();
  PGresult* result =
      PQexecParams(conn_.get(), std::string(sql).c_str(), params.size(), params.types(),
                   values.data(), params.lengths(), params.formats(), kBinary);
  const ExecStatusType status = result != nullptr ? PQresultStatus(result) : PGRES_FATAL_ERROR;
  if (status != PGRES_COMMAND_OK && status != PGRES_TUPLES_OK) fail(result, operation);
  return Result(result);
}

// ---------------------------------------------------------------------------------------------
// Transaction

Transaction::Transaction(Connection& connection, std::string_view mode, std::string_view operation)
    : connection_(connection), operation_(operation) {
  connection_.execute("BEGIN " + std::string(mode), operation_ + ": begin");
}

Transaction::~Transaction() {
  if (done_) return;
  // Best effort: on a lost connection the server has rolled back already.
  PGresult* result = PQexec(connection_.handle(), "ROLLBACK");
  PQclear(result);
}

void Transaction::commit() {
  connection_.execute("COMMIT", operation_ + ": commit");
  done_ = true;
}

}  // namespace safetymap::storage::pg
