#pragma once
// The robot's link shapes for people (GetRobot's `robots --robot`, `local inspect`) and for
// local inspect --json: one table, one JSON spelling.
#include <iosfwd>
#include <vector>

#include <google/protobuf/repeated_ptr_field.h>

#include "core/common/json.hpp"
#include "core/model/link_shapes.hpp"
#include "safetymap/v1/safetymap.pb.h"

namespace safetymap::client {

/// A table "link shape kind source size_m origin_m" after a blank line, with a column "mesh"
/// (the path, the vertices kept of the full hull's, the growth) when a shape is a hull;
/// nothing without shapes.
void print_link_shapes(const google::protobuf::RepeatedPtrField<::safetymap::v1::LinkShape>& shapes,
                       std::ostream& out);
void print_link_shapes(const std::vector<LinkShape>& shapes, std::ostream& out);

/// One line per unread collision mesh (unread_mesh_message) after a blank line; nothing
/// without any.
void print_unread_meshes(
    const google::protobuf::RepeatedPtrField<::safetymap::v1::UnreadMesh>& meshes,
    std::ostream& out);
void print_unread_meshes(const std::vector<UnreadMesh>& meshes, std::ostream& out);

/// The shapes as a JSON array of objects named as the proto's LinkShape fields.
void link_shapes_json(const std::vector<LinkShape>& shapes, JsonWriter& json);

}  // namespace safetymap::client
