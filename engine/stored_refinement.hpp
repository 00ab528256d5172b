#pragma once
// A map build's refinement in storage: its identity (hashed with the map parameters), its JSON
// in params_json, and the refined extremes as rows of map_refined_extremes.
#include <string>
#include <vector>

#include "core/refine/refine.hpp"
#include "storage/store.hpp"

namespace safetymap::engine {

/// Bytes appended to the encoded map parameters before hashing; empty when refinement is off,
/// so an unrefined map keeps the identity it had before refinement existed.
std::string refinement_identity(const BuildRefinement& refinement);

/// {"starts":4,"cuboids":"all"} or {"starts":4,"cuboids":[1,5]}.
std::string refinement_json(const BuildRefinement& refinement);

/// The "refine" member of a stored params_json (refinement off when it has none).
BuildRefinement refinement_from_params_json(const std::string& params_json);

/// Four rows (one per figure) per refined cell.
std::vector<storage::RefinedExtremeRow> refinement_rows(const MapRefinement& refinement);

/// The inverse of refinement_rows for a map; throws StorageError (kCorrupt) for rows that do not
/// fit the map (unknown cell, wrong joint count, a missing figure).
MapRefinement refinement_from_rows(const std::vector<storage::RefinedExtremeRow>& rows,
                                   const SafetyMap& map, std::int64_t map_id);

}  // namespace safetymap::engine
