#pragma once
// Copying every robot and map from one store to another (`safetymap migrate`, e.g. an SQLite
// file into PostgreSQL), each map verified by its checksum. Running it again copies nothing and
// verifies everything again.
#include <cstdint>
#include <functional>
#include <string>

#include "storage/store.hpp"

namespace safetymap::storage {

/// The blob kinds of a stored map (engine/service.cpp writes them).
inline constexpr const char* kParamsBlob = "params";
inline constexpr const char* kSamplesBlob = "samples";

struct StoreCopyReport {
  int robots_copied = 0, robots_present = 0;  // present: the same content was there already
  int maps_copied = 0, maps_present = 0;
};

/// Copies the robots of `from` (by content: a robot whose content `to` holds is kept, under its
/// name there) and their maps (by robot and parameters, with every blob and the refined
/// extremes), verifying each map in `from` first and, in `to`, that its checksum equals the
/// source's and that its blobs verify. `log` gets one line per robot and map. Throws
/// StorageError naming the robot or map: kAlreadyExists for a name that `to` gives to another
/// robot, kCorrupt for a checksum that differs (a map of the same parameters but other data).
StoreCopyReport copy_store(const Store& from, Store& to,
                           const std::function<void(const std::string&)>& log);

}  // namespace safetymap::storage
