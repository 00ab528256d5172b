#pragma once
// A map build's refinement in storage: its identity (hashed with the map parameters) and the
// refined extremes as rows of map_refined_extremes (its JSON: engine/map_params_json.hpp).
#include <string>
#include <vector>

#include "core/refine/refine.hpp"
#include "storage/store.hpp"

namespace safetymap::engine {

/// Bytes appended to the encoded map parameters before hashing; empty when refinement is off,
/// so an unrefined map keeps the identity it had before refinement existed.
std::string refinement_identity(const BuildRefinement& refinement);

/// Four rows (one per figure) per refined cell.
std::vector<storage::RefinedExtremeRow> refinement_rows(const MapRefinement& refinement);

/// The inverse of refinement_rows for a map; throws StorageError (kCorrupt) for rows that do not
/// fit the map (unknown cell, wrong joint count, a missing figure).
MapRefinement refinement_from_rows(const std::vector<storage::RefinedExtremeRow>& rows,
                                   const SafetyMap& map, std::int64_t map_id);

}  // namespace safetymap::engine
