#include "storage/store_url.hpp"

#include <cctype>
#include <cstdio>
#include <filesystem>
#include <stdexcept>
#include <utility>

#include "storage/postgres/postgres_store.hpp"
#include "storage/sqlite/sqlite_store.hpp"
#include "util/private_file.hpp"

namespace safetymap::storage {
namespace {

bool starts_with_keyword(std::string_view spec) {
  std::size_t i = 0;
  while (i < spec.size() && (std::isalpha(static_cast<unsigned char>(spec[i])) || spec[i] == '_'))
    ++i;
  if (i == 0) return false;
  while (i < spec.size() && spec[i] == ' ') ++i;
  return i < spec.size() && spec[i] == '=';
}

bool iequals(std::string_view a, std::string_view b) {
  if (a.size() != b.size()) return false;
  for (std::size_t i = 0; i < a.size(); ++i) {
    if (std::tolower(static_cast<unsigned char>(a[i])) !=
        std::tolower(static_cast<unsigned char>(b[i])))
      return false;
  }
  return true;
}

// A URI: "scheme://user:PASSWORD@host/db?password=PASSWORD&...".
std::string redact_uri(std::string_view uri) {
  std::string out(uri);
  const std::size_t authority = out.find("://") + 3;
  const std::size_t authority_end = std::min(out.find_first_of("/?", authority), out.size());
  const std::size_t at = out.rfind('@', authority_end);
  if (at != std::string::npos && at >= authority) {
    const std::size_t colon = out.find(':', authority);
    if (colon != std::string::npos && colon < at) out.replace(colon + 1, at - colon - 1, "***");
  }
  const std::size_t query = out.find('?');
  if (query == std::string::npos) return out;
  std::size_t start = query + 1;
  while (start <= out.size()) {
    std::size_t end = out.find('&', start);
    if (end == std::string::npos) end = out.size();
    const std::size_t equals = out.find('=', start);
    if (equals != std::string::npos && equals < end &&
        iequals(std::string_view(out).substr(start, equals - start), "password")) {
      out.replace(equals + 1, end - equals - 1, "***");
      end = equals + 4;
    }
    start = end + 1;
  }
  return out;
}

// A keyword string: "host=h password = 'it''s' dbname=d" (values bare or single-quoted with
// backslash escapes).
std::string redact_keywords(std::string_view text) {
  std::string out;
  std::size_t i = 0;
  const auto space = [&](std::size_t at) {
    return at < text.size() && std::isspace(static_cast<unsigned char>(text[at]));
  };
  while (i < text.size()) {
    while (space(i)) out.push_back(text[i++]);
    const std::size_t key_start = i;
    while (i < text.size() && text[i] != '=' && !space(i)) ++i;
    const std::string_view key = text.substr(key_start, i - key_start);
    out += key;
    while (space(i)) out.push_back(text[i++]);
    if (i >= text.size() || text[i] != '=') continue;
    out.push_back(text[i++]);
    while (space(i)) out.push_back(text[i++]);
    std::string value;
    if (i < text.size() && text[i] == '\'') {
      value.push_back(text[i++]);
      while (i < text.size() && text[i] != '\'') {
        if (text[i] == '\\' && i + 1 < text.size()) value.push_back(text[i++]);
        value.push_back(text[i++]);
      }
      if (i < text.size()) value.push_back(text[i++]);
    } else {
      while (i < text.size() && !space(i)) {
        if (text[i] == '\\' && i + 1 < text.size()) value.push_back(text[i++]);
        value.push_back(text[i++]);
      }
    }
    out += iequals(key, "password") ? "***" : value;
  }
  return out;
}

// The options both backends have, taken from `options`.
template <typename BackendOptions>
BackendOptions backend_options(StoreOptions& options) {
  BackendOptions out;
  out.read_only = options.read_only;
  out.busy_timeout = options.busy_timeout;
  out.test_after_blob_insert = std::move(options.test_after_blob_insert);
  out.test_after_write = std::move(options.test_after_write);
  return out;
}

}  // namespace

StoreLocation parse_store_location(std::string_view spec, std::string_view flag) {
  if (spec.empty()) {
    throw StorageError(ErrorKind::kInvalidArgument,
                       std::string(flag) +
                           ": must name a database (FILE, sqlite:FILE, "
                           "postgresql://... or host=... dbname=...)");
  }
  if (spec.starts_with("sqlite:")) {
    const std::string path(spec.substr(7));
    if (path.empty()) {
      throw StorageError(ErrorKind::kInvalidArgument,
                         std::string(flag) + ": 'sqlite:' must be followed by a file name");
    }
    return {Backend::kSqlite, path, path};
  }
  if (spec.starts_with("postgresql://") || spec.starts_with("postgres://") ||
      starts_with_keyword(spec)) {
    return {Backend::kPostgres, std::string(spec), redact_dsn(spec)};
  }
  return {Backend::kSqlite, std::string(spec), std::string(spec)};
}

std::string redact_dsn(std::string_view dsn) {
  if (dsn.find("://") != std::string_view::npos) return redact_uri(dsn);
  return redact_keywords(dsn);
}

std::string read_password_file(const std::string& path) {
  const std::string what = "--db-password-file '" + path + "'";
  std::string text = read_private_file(path, what);
  text.erase(std::min(text.find('\n'), text.size()));
  if (!text.empty() && text.back() == '\r') text.pop_back();
  if (text.empty())
    throw std::runtime_error(what + ": the first line is empty; it holds the password");
  return text;
}

OpenedStore open_store(std::string_view spec, StoreOptions options) {
  OpenedStore opened;
  opened.location = parse_store_location(spec);
  const StoreLocation& location = opened.location;
  if (location.backend == Backend::kSqlite) {
    if (!options.password.empty()) {
      throw StorageError(ErrorKind::kInvalidArgument,
                         "--db-password-file: the database " + location.display +
                             " is an SQLite file, which has no password");
    }
    opened.created = location.target == ":memory:" || !std::filesystem::exists(location.target);
    SqliteStoreOptions sqlite = backend_options<SqliteStoreOptions>(options);
    sqlite.max_read_connections = options.max_connections;
    sqlite.max_size_bytes = options.max_size_bytes;
    sqlite.max_size_name = std::move(options.max_size_name);
    opened.store = std::make_unique<SqliteStore>(location.target, std::move(sqlite));
    return opened;
  }
  if (options.max_size_bytes > 0) {
    throw StorageError(ErrorKind::kInvalidArgument,
                       options.max_size_name +
                           ": a size limit applies to SQLite files only, not "
                           "to the PostgreSQL database " +
                           location.display);
  }
  PostgresStoreOptions postgres = backend_options<PostgresStoreOptions>(options);
  postgres.max_connections = options.max_connections;
  postgres.statement_cache = options.postgres_prepared_statements;
  postgres.password = std::move(options.password);
  postgres.timeout = options.timeout;
  postgres.on_stall = std::move(options.on_stall);
  auto store = std::make_unique<PostgresStore>(location.target, std::move(postgres));
  opened.created = store->created_schema();
  opened.store = std::move(store);
  return opened;
}

}  // namespace safetymap::storage
