#pragma once
// JSON lines of the local inspect and query results, and of the remote commands' replies.
#include <string>
#include <vector>

#include <google/protobuf/message.h>

#include "engine/query.hpp"

namespace safetymap::client {

/// With shapes, the key link_shapes (link_shapes_json) after the figures.
std::string inspect_json(const std::vector<std::string>& joint_names,
                         const engine::InspectResult& result,
                         const std::vector<LinkShape>& shapes = {});

std::string query_json(const Eigen::Ref<const VecX>& q, const engine::QueryRequest& request,
                       const engine::QueryResult& result);

/// The snake_case proto3 JSON of a message, every field printed (the CLI's --json of a reply).
std::string proto_json(const google::protobuf::Message& message);
/// proto_json with each enum value spelled as query --json spells it: without the enum's
/// prefix, in lower case (BINDING_LIMIT_FORCE -> "force", VELOCITY_STATUS_UNREACHABLE ->
/// "unreachable").
std::string proto_json_plain_enums(const google::protobuf::Message& message);

}  // namespace safetymap::client
