#pragma once
// Internal: the PostgreSQL dialect of the schema's migrations, to the versions of
// storage/schema_versions.hpp (the SQLite dialect is storage/sqlite/migrations.hpp).
#include <optional>
#include <string>

#include "storage/postgres/connection.hpp"
#include "storage/schema_versions.hpp"

namespace safetymap::storage::schema {

/// The versions in schema_meta; std::nullopt for a database without tables (in the current
/// schema). Throws kIncompatibleSchema for one with tables but no (valid) schema_meta; `where`
/// names the database in messages.
std::optional<Versions> read_versions(pg::Connection& db, const std::string& where);

/// Brings the database to kCurrentVersion in one transaction, under the migration lock (the
/// versions are read again under it: another replica may have migrated meanwhile). Databases at
/// or above the current version are not touched. Returns the schema version found.
int migrate(pg::Connection& db, const std::string& where);

}  // namespace safetymap::storage::schema
