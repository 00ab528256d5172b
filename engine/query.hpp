#pragma once
// Use cases on one configuration, shared by the CLI's local commands and the server:
// inspect (kinematics and dynamics) and query (payload, reflected masses, every velocity mode).
#include <optional>
#include <string>
#include <vector>

#include "core/biomech/iso_ts_15066.hpp"
#include "core/payload/payload.hpp"
#include "core/safety_map/payload_map.hpp"
#include "core/velocity/velocity.hpp"
#include "engine/whole_arm.hpp"

namespace safetymap::engine {

struct InspectResult {
  int dof = 0;
  Pose X_WE;
  Mat6X J_WE;
  MatX M;
  Mat6 K_pseudo;
  std::optional<ReflectedMass> reflected;  // at the point, when a direction was given
  /// Why K_pseudo and the reflected mass are missing (a mass matrix that is not positive
  /// definite); empty when they are computed. Pose, Jacobian and M are always computed.
  std::string dynamics_not_applicable;
};

/// Kinematics and dynamics at q; with u, the payload-free reflected mass at p_EP (tip axes).
/// Throws InvalidInput for a q of the wrong size, not finite or outside the joint limits.
InspectResult inspect(const Model& model, Workspace& ws, const Eigen::Ref<const VecX>& q,
                      const Vec3& p_EP, const std::optional<Vec3>& u);

struct QueryRequest {
  IsoOptions iso;                       // body regions for a safe velocity at every point
  std::optional<Payload> payload;       // its points of interest are ignored: use `points`; its
                                        // shape adds the leading point along u
  std::vector<PointOfInterest> points;  // tip axes
  Vec3 u = Vec3::UnitX();               // motion direction, W axes (normalised here)
  std::optional<Vec3> axis;             // for omega_axis, W axes
  UpdateMethod method = UpdateMethod::kExact;
  /// With joint velocities: every checked point of the links' shapes too (QueryResult::links),
  /// compared with its link's regions (link_regions, else the robot's, else iso.regions).
  std::optional<VecX> qd;
  std::map<std::string, std::vector<std::string>> link_regions;
};

/// Every velocity figure at one point. lever_arm maps the tip's omega_free optimum to the point.
/// The ISO/TS 15066 comparison of one point with one body region.
struct RegionVelocity {
  std::string region;
  SafeVelocity limit;           // for the point's exact reflected mass along u
  double allowed_velocity_mps;  // min(omega_free, v_max)
  bool robot_faster;            // omega_free > v_max: the robot must slow down
};

struct PointVelocities {
  VelocityModes modes;
  VelocityResult lever_arm;
  // One per region of compared_regions(iso.regions, the point's contact), in that order.
  std::vector<RegionVelocity> regions;
};

/// The payload shape's leading point along u at this configuration, and its figures.
struct LeadingPointResult {
  Vec3 p_EP = Vec3::Zero();  // tip axes, from the tip origin
  ReflectedMass mass;        // exact, payload included
  PointVelocities velocities;
};

/// One checked point of a link's shape, named (the whole arm, with joint velocities).
struct LinkPointFigures {
  std::string link;
  std::string point;   // "capsule0.end1"
  std::string region;  // the binding region; empty when not compared
  LinkPointSpeed figures;
};

struct QueryResult {
  ReflectedMass tip_mass;                 // exact, payload included when given
  std::vector<ReflectedMass> point_mass;  // exact, per point of interest
  MethodMass method;                      // the chosen method at the tip, with its error
  PointVelocities tip;
  std::vector<PointVelocities> points;
  std::optional<LeadingPointResult> leading;  // when the payload has a shape
  std::vector<LinkPointFigures> links;        // with joint velocities: every checked point
  std::optional<std::size_t> limiting;        // into links: the largest ratio
  std::vector<std::string> link_warnings;     // e.g. centres that do not move
};

/// The methods a query accepts, as a user spells them: exact, schur, rotation_locked, point_mass.
/// Throws InvalidInput naming the value and listing only these (from_scratch, the test
/// reference, is refused with its reason).
UpdateMethod parse_query_method(std::string_view name);

/// Throws InvalidInput for a region that is not an ISO/TS 15066 body region (listing them) or
/// is given twice.
void check_regions(const IsoOptions& iso);

/// Throws InvalidInput for a bad direction, axis, payload or configuration, or a robot without
/// velocity limits; NotApplicable when the method does not apply here (e.g. schur with n < 6).
/// Returns the payload's warnings (validate_payload's; none without a payload), so that a caller
/// reports them without validating the payload again.
std::vector<std::string> validate_query(const Model& model, const QueryRequest& request);

/// Runs one query; `request` must have passed validate_query. Throws InvalidInput for a q of
/// the wrong size, not finite or outside the joint limits.
QueryResult query(const Model& model, Workspace& ws, VelocitySolver& solver,
                  const Eigen::Ref<const VecX>& q, const QueryRequest& request);

}  // namespace safetymap::engine
