#pragma once
// The map-parameter record stored with every map (maps.params_json) and read back by the
// service and the server: one codec, so writer and readers agree on every field.
//   {"cuboid_side_m":0.25,"samples":10000,"seed":1,"reference_point_m":[0,0,0],
//    "directions":[[1,0,0],...],"bounds_min_m":[...],"bounds_max_m":[...],
//    "refine":{"starts":4,"cuboids":"all"}}
// bounds_* only for bounded maps, refine only for refined ones. Doubles have 17 significant
// digits and the seed is an exact unsigned integer, so the text reads back bit for bit.
#include <string>

#include "core/refine/refine.hpp"
#include "core/safety_map/safety_map.hpp"

namespace safetymap::engine {

struct StoredMapParams {
  MapParams params;
  BuildRefinement refine;  // enabled when the record has a "refine" member
};

std::string map_params_json(const MapParams& params, const BuildRefinement& refine = {});

/// The inverse of map_params_json; throws InvalidInput("params_json: ...") naming a missing or
/// malformed member.
StoredMapParams map_params_from_json(const std::string& text);

}  // namespace safetymap::engine
