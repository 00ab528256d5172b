#pragma once
// Conversions of trajectories and speed limits (CheckTrajectory, StreamSpeedLimit) between
// safetymap.v1 messages and engine types. The server converts requests to the engine and results
// to replies; the CLI sends its engine request as a message, and prints replies, its local ones
// too (converted by the same functions), so that local and remote output are the same.
#include <optional>
#include <string>
#include <vector>

#include "engine/time_optimal.hpp"
#include "engine/trajectory.hpp"
#include "safetymap/v1/safetymap.pb.h"

namespace safetymap::rpc {

namespace pb = ::safetymap::v1;

pb::ContactType to_proto(ContactType contact);

/// The waypoints, payload, points and resolution; the regions and contact unchecked (the server
/// checks them, with their field names, once).
engine::TrajectoryRequest from_proto(const pb::CheckTrajectoryRequest& request);
/// The inverse (not the robot or the detail).
void to_proto(const engine::TrajectoryRequest& request, pb::CheckTrajectoryRequest* out);
/// A speed-limit stream's setup as a request without waypoints.
engine::TrajectoryRequest from_proto(const pb::SpeedLimitSetup& setup);
void to_proto(const engine::TrajectoryRequest& setup, pb::SpeedLimitSetup* out);

/// A waypoint without joint velocities has an empty joint_velocities_radps.
engine::TrajectoryWaypoint from_proto(const pb::TrajectoryWaypoint& waypoint);
void to_proto(const engine::TrajectoryWaypoint& waypoint, pb::TrajectoryWaypoint* out);

/// `regions` are the point's compared regions (PointSpeed::region indexes them).
void to_proto(const engine::PointSpeed& speed, const std::vector<std::string>& regions,
              pb::PointSpeed* out);
/// Where the speed limit binds, at `sample` of a trajectory check or a state (t_s and the
/// segment unset).
void to_proto(const engine::TrajectorySample& sample, int point, const std::string& point_name,
              const std::vector<std::string>& regions, pb::SpeedLimitLocation* out);

/// The whole check: samples as `detail` says, the summary, the retiming (when there is one) and
/// the notes as warnings. `joint_names` name the joint limit's joint.
void to_proto(const engine::TrajectoryCheck& check,
              const std::optional<engine::RetimedTrajectory>& retimed, pb::TrajectoryDetail detail,
              const std::vector<std::string>& joint_names, pb::CheckTrajectoryResponse* out);
/// How many samples a reply lists under `detail` (the first and last of every segment, all,
/// or none) for a check of `segments` segments; throws InvalidInput for an unknown detail.
std::size_t listed_samples(pb::TrajectoryDetail detail, std::size_t segments,
                           std::size_t samples_per_segment);

/// A TIME_OPTIMAL request: `path` (the request's trajectory, as checked by the server), the grid
/// (0: the default), the period (0: the default) and the acceleration limits for `joint_names`:
/// each joint's own, else acceleration_limit_all_radps2, else `robot_limits[j]` (the robot's
/// stored ones, Model::acceleration_limits) when given and finite. Throws InvalidInput naming an
/// unknown or repeated joint, and every joint left without one with both ways to give one.
engine::TimeOptimalRequest time_optimal_from_proto(const pb::CheckTrajectoryRequest& request,
                                                   engine::TrajectoryRequest path,
                                                   const std::vector<std::string>& joint_names,
                                                   const VecX* robot_limits = nullptr);
/// The time-optimal reply: the points, the timing (grid, samples, limiting stretches) and the
/// warnings; with `grid_bounds` (the request's) each grid point's bounds on s-dot too.
void to_proto(const engine::TimeOptimalTrajectory& result,
              const std::vector<std::string>& joint_names, pb::CheckTrajectoryResponse* out,
              bool grid_bounds = false);

/// One state's reply (not its sequence, points or warnings).
void to_proto(const engine::StateSpeedLimit& state, const engine::SpeedLimitPlan& plan,
              pb::SpeedLimitResponse* out);
/// A plan's point names and regions, and its notes, for the first reply after a setup.
void describe(const engine::SpeedLimitPlan& plan, pb::SpeedLimitResponse* out);

}  // namespace safetymap::rpc
