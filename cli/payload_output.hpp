#pragma once
// The one table of `payload` and `local payload-map` (an UpdatePayload reply, from the server or
// built by the same conversion locally), so both print the same columns and bytes; and the
// region columns that `map` shares with it.
#include <google/protobuf/repeated_ptr_field.h>

#include <iosfwd>
#include <string>
#include <vector>

#include "cli/flags/shared_flags.hpp"
#include "safetymap/v1/safetymap.pb.h"

namespace safetymap::client {

/// "+x" for the unit axes, else the components.
std::string direction_label(const ::safetymap::v1::Vec3& v, bool full);

/// Per region: its safe median velocity, its binding limit and its fraction faster.
std::vector<std::string> region_header(const std::vector<std::string>& regions);

/// The cells of the columns `names` from a point's regions ("-" for a region it was not compared
/// with: another point's contact region).
void region_cells(std::vector<std::string>& row, const std::vector<std::string>& names,
                  const google::protobuf::RepeatedPtrField<::safetymap::v1::RegionFigures>& regions,
                  bool full);

/// --json: the reply as proto3 JSON; otherwise one row per cell and point: cuboid, direction,
/// point, samples, the reflected mass, with `velocities` the velocity medians, then the region
/// columns of every point's regions in order of first appearance.
void print_payload_table(const ::safetymap::v1::UpdatePayloadResponse& response, bool velocities,
                         OutputFormat format, std::ostream& out);

}  // namespace safetymap::client
