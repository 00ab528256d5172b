#pragma once
// Internal: the versioned schema of a SqliteStore database and its migrations.
#include <optional>

#include "storage/sqlite.hpp"

namespace safetymap::storage::schema {

/// The schema version this build writes. Bump it together with a new entry in schema.cpp.
inline constexpr int kCurrentVersion = 3;

struct Versions {
  int schema_version = 0;      // the version the database is at
  int compatible_version = 0;  // the oldest code version that can still read and write it
};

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
