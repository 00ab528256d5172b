#pragma once
// Conversions of a map view (GetMapRequest.view, GetMapResponse.view) between safetymap.v1
// messages and engine/map_view.hpp. The server and the CLI's local `map --view` both use them,
// so that local and remote views are the same message.
#include "engine/map_view.hpp"
#include "safetymap/v1/safetymap.pb.h"

namespace safetymap::rpc {

namespace pb = ::safetymap::v1;

/// The view of `request` (its view, directions, regions and contact); throws InvalidInput
/// naming the field and value for an unknown enum value, cuboids or a series_limit.
engine::MapViewRequest view_from_proto(const pb::GetMapRequest& request);

void to_proto(const engine::MapView& view, pb::MapView* out);

}  // namespace safetymap::rpc
