#pragma once
// Internal: the SQLite dialect of the schema's migrations, to the versions of
// storage/schema_versions.hpp (the PostgreSQL dialect is storage/postgres/migrations.hpp).
#include <optional>

#include "storage/schema_versions.hpp"
#include "storage/sqlite/database.hpp"

namespace safetymap::storage::schema {

/// The versions recorded in schema_meta; std::nullopt for an empty database. Throws
/// kIncompatibleSchema for a database with tables but no (valid) schema_meta.
std::optional<Versions> read_versions(Database& db);

/// Throws kSchemaTooNew if this build cannot use a database with these versions.
void check_supported(const Database& db, const std::optional<Versions>& versions);

/// Brings the database to kCurrentVersion in one BEGIN IMMEDIATE transaction (a crash or error
/// leaves it at its old version). Databases at or above the current version are not touched.
/// Returns the schema version found.
int migrate(Database& db);

}  // namespace safetymap::storage::schema
