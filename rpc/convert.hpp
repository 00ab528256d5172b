#pragma once
// Conversions between safetymap.v1 messages and core / engine types, both directions. The
// server uses proto -> core for requests and core -> proto for replies; the CLI uses the reverse
// of the query reply so that `safetymap query --json` prints exactly what `local query` prints.
#include <span>
#include <string>
#include <vector>

#include "core/biomech/iso_ts_15066.hpp"
#include "core/refine/refine.hpp"
#include "core/safety_map/payload_map.hpp"
#include "engine/query.hpp"
#include "engine/service.hpp"
#include "safetymap/v1/safetymap.pb.h"

namespace safetymap::rpc {

namespace pb = ::safetymap::v1;

// Basic types.
Vec3 from_proto(const pb::Vec3& v);
void to_proto(const Vec3& v, pb::Vec3* out);
void to_proto(const Stats& s, pb::Stats* out);
Stats from_proto(const pb::Stats& s);

ContactType from_proto(pb::ContactType contact);
UpdateMethod from_proto(pb::UpdateMethod method);
pb::UpdateMethod to_proto(UpdateMethod method);
pb::VelocityStatus to_proto(VelocityStatus status);
VelocityStatus from_proto(pb::VelocityStatus status);

// Map parameters: unset fields take the MapParams defaults.
MapParams from_proto(const pb::MapParameters& params);
void to_proto(const MapParams& params, pb::MapParameters* out);

// Refinement of a map build (unset or disabled: off). Throws InvalidInput for cuboids or starts
// given with refinement disabled.
BuildRefinement refinement_from_proto(const pb::MapParameters& params);
void to_proto(const BuildRefinement& refine, pb::Refinement* out);
void to_proto(const CuboidRefinement& cell, pb::RefinedRanges* out);
pb::BuildPhase to_proto(BuildPhase phase);

// Payload, its shape, points and contacts (empty point names become "poi<index>"). A box's
// rotation travels as URDF rpy (rotation_from_rpy / rpy_from_rotation).
Payload from_proto(const pb::Payload& payload);
void to_proto(const Payload& payload, pb::Payload* out);
PayloadShape from_proto(const pb::PayloadShape& shape);
void to_proto(const PayloadShape& shape, pb::PayloadShape* out);
PressureContact from_proto(const pb::Contact& contact);
void to_proto(const PressureContact& contact, pb::Contact* out);
/// One point; `index` numbers it when it has no name ("poi<index>").
PointOfInterest from_proto(const pb::PointOfInterest& point, std::size_t index);
void to_proto(const PointOfInterest& point, pb::PointOfInterest* out);
std::vector<PointOfInterest> from_proto(
    const google::protobuf::RepeatedPtrField<pb::PointOfInterest>& points);
void to_proto(const std::vector<PointOfInterest>& points,
              google::protobuf::RepeatedPtrField<pb::PointOfInterest>* out);
pb::BindingLimit to_proto(BindingLimit binding);
BindingLimit from_proto(pb::BindingLimit binding);

// Robots and maps.
/// The robot a RegisterRobot request describes (overrides as from_proto below).
engine::RobotSpec from_proto(const pb::RegisterRobotRequest& request);
void to_proto(const engine::Robot& robot, int map_count, pb::Robot* out);
/// One joint of the chain, after overrides.
void to_proto(const Dof& dof, pb::Joint* out);
/// Capsules and link regions as a request gives them. Throws InvalidInput naming the field: a
/// segment of neither 0 nor 6 numbers, a link repeated in link_regions, more than
/// kMaxLinkShapes capsules.
LinkOptions from_proto(const google::protobuf::RepeatedPtrField<pb::LinkCapsule>& capsules,
                       const google::protobuf::RepeatedPtrField<pb::LinkRegions>& regions);
void to_proto(const LinkOptions& links,
              google::protobuf::RepeatedPtrField<pb::LinkCapsule>* capsules,
              google::protobuf::RepeatedPtrField<pb::LinkRegions>* regions);
/// Adds a request's mesh hulls and unread meshes to `out`. Throws InvalidInput naming the field:
/// more than kMaxLinkShapes meshes, vertices not in triples or more than kMaxHullVertices, a
/// reason empty or longer than kMaxUnreadReasonBytes. The loader checks the rest.
inline constexpr std::size_t kMaxUnreadReasonBytes = 4096;
void add_meshes(const google::protobuf::RepeatedPtrField<pb::LinkHull>& hulls,
                const google::protobuf::RepeatedPtrField<pb::UnreadMesh>& unread, LinkOptions& out);
void to_proto(const LinkOptions& links, google::protobuf::RepeatedPtrField<pb::LinkHull>* hulls,
              google::protobuf::RepeatedPtrField<pb::UnreadMesh>* unread);
void to_proto(const std::vector<UnreadMesh>& meshes,
              google::protobuf::RepeatedPtrField<pb::UnreadMesh>* out);
void to_proto(const std::map<std::string, std::vector<std::string>>& link_regions,
              google::protobuf::RepeatedPtrField<pb::LinkRegions>* out);
void to_proto(const LinkShape& shape, pb::LinkShape* out);
std::map<std::string, JointOverride> from_proto(
    const google::protobuf::RepeatedPtrField<pb::JointOverride>& overrides);
/// A stored map's identity; `map` may be null (lists), then cuboid_count is 0 and params are
/// read from the record's params_json (the refinement always is).
void to_proto(const storage::MapRecord& record, const SafetyMap* map, pb::MapInfo* out);
void to_proto(const RegionSummary& region, pb::RegionFigures* out);

// ISO/TS 15066 Tables A.2 and A.3: a region with its locations and its transient limits (twice
// the quasi-static ones, 0 where the region permits no transient contact).
void to_proto(const BodyRegion& region, pb::BodyRegionInfo* out);
void to_proto(std::span<const BodyRegion> regions, pb::ListBodyRegionsResponse* out);

// Map cells (GetMap).
/// A cuboid's id, index, bounds and sample count (not its directions).
void to_proto(const Cuboid& cuboid, int cuboid_id, pb::Cuboid* out);
/// One direction's figures of a cell (not the refinement, regions or series).
void to_proto(const DirectionSummary& summary, int direction, pb::DirectionCell* out);
/// Appends the cell's per-sample reflected mass and omega_free in `direction` (the series).
void add_sample_series(const SafetyMap& map, const Cuboid& cuboid, int direction,
                       pb::DirectionCell* out);

// A payload on a map (UpdatePayload).
void to_proto(const PointSummary& point, pb::PointFigures* out);
void to_proto(const PayloadCell& cell, pb::PayloadCell* out);

// Queries.
engine::QueryRequest from_proto(const pb::QueryPointRequest& request);
void to_proto(const VelocityResult& v, pb::Velocity* out);
VelocityResult from_proto(const pb::Velocity& v);
void to_proto(const ReflectedMass& m, pb::ReflectedMass* out);
ReflectedMass from_proto(const pb::ReflectedMass& m);
/// Fills tip, points and method (not the safe velocities, not joint_positions_rad).
void to_proto(const engine::QueryResult& result, const engine::QueryRequest& request,
              pb::ConfigurationResult* out);
/// The inverse of to_proto above.
engine::QueryResult from_proto(const pb::ConfigurationResult& result);

/// Samples [first, first + count) of `map` (count > 0, within the map) as one block.
void to_proto(const SafetyMap& map, std::int64_t first, int count, pb::SampleBlock* out);
/// A region's safe velocity for a point whose robot velocity is `robot_velocity_mps`: the
/// allowed velocity is the smaller of the two, and the robot is faster when it exceeds v_max.
void to_proto(const std::string& region, const SafeVelocity& safe, double robot_velocity_mps,
              pb::SafeVelocity* out);

}  // namespace safetymap::rpc
