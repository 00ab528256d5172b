#pragma once
// The versioned schema shared by every backend: the one list of versions and compatible versions
// that each backend's migrations (storage/sqlite/migrations.hpp, storage/postgres/migrations.hpp)
// bring a database to, and the checks on a database's recorded versions. Neutral: it includes
// neither SQLite nor libpq.
#include <iterator>
#include <optional>
#include <string_view>

namespace safetymap::storage::schema {

/// The compatible_version recorded once a database is at version i + 1: the oldest code version
/// that can still read and write it. Version 2 is not safe for version-1 code to write (it would
/// store maps without checksums); version-2 code may use a version-3 database (it ignores the
/// refined extremes, and a map it stores has none). Version 4 (robots' other names) is not safe
/// for older code to write (it could give a taken name to another robot). Version-4 code may use
/// a version-5 database (it ignores the per-cuboid figures, and a map it stores has none: they are
/// computed from its samples when read). Version-4 and version-5 code may use a version-6
/// database (they ignore the figure columns; a map they store has none, and this build reads its
/// figures from its version-5 row or its samples, then adds its columns). Append one entry per new
/// version, and the migration of every backend with it.
inline constexpr int kCompatibleVersions[] = {1, 2, 2, 4, 4, 4};

/// The schema version this build writes.
inline constexpr int kCurrentVersion = static_cast<int>(std::size(kCompatibleVersions));
inline constexpr int kCurrentCompatibleVersion = kCompatibleVersions[kCurrentVersion - 1];

struct Versions {
  int schema_version = 0;      // the version the database is at
  int compatible_version = 0;  // the oldest code version that can still read and write it
};

/// Throws kSchemaTooNew if this build cannot use a database with these versions; `where` names
/// the database ("open FILE").
void check_supported(std::string_view where, const std::optional<Versions>& versions);

/// Throws kIncompatibleSchema unless a read-only store can use the database as it is (at the
/// current version or a newer compatible one: a read-only store cannot migrate).
void check_current_for_read_only(std::string_view where, const std::optional<Versions>& versions);

}  // namespace safetymap::storage::schema
