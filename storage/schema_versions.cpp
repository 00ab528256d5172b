#include "storage/schema_versions.hpp"

#include <string>

#include "storage/error.hpp"

namespace safetymap::storage::schema {

void check_supported(std::string_view where, const std::optional<Versions>& versions) {
  if (versions && versions->compatible_version > kCurrentVersion) {
    throw StorageError(ErrorKind::kSchemaTooNew, std::string(where) + ": database schema version " +
                                                     std::to_string(versions->schema_version) +
                                                     " is newer than this build supports (" +
                                                     std::to_string(kCurrentVersion) +
                                                     "); upgrade safetymapd");
  }
}

void check_current_for_read_only(std::string_view where, const std::optional<Versions>& versions) {
  check_supported(where, versions);
  if (!versions || versions->schema_version < kCurrentVersion) {
    throw StorageError(ErrorKind::kIncompatibleSchema,
                       std::string(where) + ": database schema version " +
                           std::to_string(versions ? versions->schema_version : 0) +
                           " is older than this build (" + std::to_string(kCurrentVersion) +
                           ") and the store is read-only; open it read-write once to migrate");
  }
}

}  // namespace safetymap::storage::schema
