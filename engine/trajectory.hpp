#pragma once
// Checking a joint trajectory against ISO/TS 15066 and retiming it (docs/trajectory.md).
//
// The trajectory is the linear interpolation in joint space between waypoints (q_k, t_k).
// Joint velocities:
// - from the time stamps (no qd given): segment k moves at the constant
//   qd = (q[k+1] - q[k]) / (t[k+1] - t[k]), the exact velocity of the interpolated path; a
//   waypoint is checked twice, as the end of segment k-1 (with its velocity) and the start of
//   segment k;
// - given at every waypoint: interpolated linearly between the waypoints, like q; they are not
//   checked against the time stamps.
// Each segment is checked at resolution + 2 samples, both ends included, and re-checked between
// them at kVerificationFactor (engine/time_optimal.hpp) sub-samples per checked interval.
#include <atomic>
#include <cstddef>
#include <optional>
#include <string>
#include <vector>

#include "core/biomech/iso_ts_15066.hpp"
#include "core/payload/payload.hpp"
#include "core/safety_map/payload_map.hpp"
#include "engine/whole_arm.hpp"

namespace safetymap::engine {

/// Limits on a request's size.
inline constexpr std::size_t kMaxTrajectoryWaypoints = 100'000;
inline constexpr int kMaxTrajectoryResolution = 1'000;         // samples between waypoints
inline constexpr std::size_t kMaxTrajectorySamples = 200'000;  // checked samples in all
/// A point slower than this has no motion direction: no u, no mass, ratio 0.
inline constexpr double kNoMotionSpeedMps = 1e-9;
/// The name under which results report the tip.
inline constexpr std::string_view kTipPointName = "tip";

struct TrajectoryWaypoint {
  double t_s = 0.0;
  VecX q;
  std::optional<VecX> qd;  // give at every waypoint or at none (then from the time stamps)
};

struct TrajectoryPoint {
  PointOfInterest point;             // tip axes; its contact adds its location's region
  std::vector<std::string> regions;  // empty: the request's default regions
};

struct TrajectoryRequest {
  std::vector<TrajectoryWaypoint> waypoints;
  IsoOptions iso;                  // the default body regions (tip, leading point and every
                                   // point without its own) and the contact type
  std::optional<Payload> payload;  // its points are ignored: use `points`; with a shape, the
                                   // leading point is checked too
  std::vector<TrajectoryPoint> points;
  int resolution = 0;  // samples checked strictly between two waypoints
};

/// One point at one sample.
struct PointSpeed {
  double speed_mps = 0.0;               // |J_P qd|, linear part
  std::optional<Vec3> u;                // v / |v|, W axes; empty: no motion
  std::optional<ReflectedMass> mass;    // exact along u, payload included; empty: no motion
  std::optional<double> permitted_mps;  // the smallest over the point's regions; no motion: empty
  int region = -1;                      // index into TrajectoryCheck::regions[point]; -1: none
  BindingLimit binding = BindingLimit::kForce;  // of that region
  double ratio = 0.0;                           // speed / permitted (0 with no motion)
};

struct TrajectorySample {
  int segment = 0;  // between waypoints segment and segment + 1
  int step = 0;     // 0 (at waypoint segment) to resolution + 1 (at waypoint segment + 1)
  double t_s = 0.0;
  VecX q;
  VecX qd;
  std::vector<PointSpeed> points;     // in TrajectoryCheck::point_names order
  double joint_velocity_ratio = 0.0;  // max over joints of |qd_i| / qd_max_i
  int joint = 0;                      // that joint
};

/// Where the speed limit binds: a sample, a point and a region.
struct SpeedLimitLocation {
  int sample = 0;
  int point = 0;
  int region = 0;
};

struct JointLimitLocation {
  int sample = 0;
  int joint = 0;
};

struct TrajectoryCheck {
  std::vector<std::string> point_names;           // tip, points of interest, kLeadingPointName
  std::vector<std::vector<std::string>> regions;  // compared regions, per point
  std::vector<TrajectorySample> samples;
  // ISO/TS 15066: the largest uniform velocity scaling s <= 1 with every checked speed at or
  // below its permitted speed, min(1, 1 / max_ratio); 0 where a region permits no contact.
  double max_ratio = 0.0;
  double iso_scaling = 1.0;
  std::optional<SpeedLimitLocation> limiting;  // the largest ratio; empty when nothing moves
  // Joint velocity limits alone: min(1, 1 / joint_velocity_ratio).
  double joint_velocity_ratio = 0.0;
  double joint_scaling = 1.0;
  JointLimitLocation joint_limiting;
  std::vector<int> segments_over_joint_limits;  // where the input exceeds a joint limit
  // The same model re-checked from scratch at kVerificationFactor sub-intervals per checked
  // interval, every point and limit: the checked samples are among the re-check samples (bit for
  // bit), so verified_max_ratio >= max_ratio and verified_joint_velocity_ratio >=
  // joint_velocity_ratio. No per-sample output is kept.
  double verified_max_ratio = 0.0;
  double verified_joint_velocity_ratio = 0.0;
  std::size_t verified_samples = 0;
  std::vector<std::string> notes;  // the modelling assumptions applied
};

/// The largest ratios of a trajectory re-checked between its samples (see TrajectoryCheck).
struct TrajectoryVerification {
  double max_ratio = 0.0;
  double joint_velocity_ratio = 0.0;
  std::size_t samples = 0;
};

struct RetimedTrajectory {
  std::vector<TrajectoryWaypoint> waypoints;  // same q, new t_s (and qd, when given)
  std::vector<double> segment_factors;        // each segment's duration multiplier (>= 1)
  double added_time_s = 0.0;
  double max_ratio = 0.0;  // of the retimed trajectory, checked again from scratch
  int passes = 0;          // checks of the retimed trajectory (the last one gave max_ratio)
  bool converged = false;  // max_ratio <= 1 and every joint velocity within its limit
  // The retimed trajectory re-checked between its samples, as TrajectoryCheck's verified ratios.
  double verified_max_ratio = 0.0;
  double verified_joint_velocity_ratio = 0.0;
  bool holds_between_samples = false;  // both verified ratios <= 1 + kVerificationTolerance
  std::string warning;                 // by how much it does not hold; empty when it holds
};

/// A point as checked: where it is on the tip body, its contact and the regions it is compared
/// with (compared_regions of its own or the default regions and its contact).
struct PlannedPoint {
  Vec3 p_EP = Vec3::Zero();
  std::optional<PressureContact> contact;
  std::vector<std::string> regions;
  std::vector<RegionSpeedLaw> laws;  // per region, for the request's contact type
  int link_point = -1;  // a checked point of a link's shape: its index in SpeedLimitPlan::links
};

/// The points a request checks (tip, points of interest, leading point) with their names and
/// regions, and the notes on the assumptions applied. Depends on the request's payload, points
/// and regions only, not on its waypoints.
struct SpeedLimitPlan {
  std::vector<PlannedPoint> points;
  std::vector<std::string> point_names;
  bool leading = false;  // the payload shape's leading point follows the points
  // The robot with the payload fixed to its tip body (attach_payload): every state's dynamics,
  // so that K_pseudo and M already hold the payload (docs/trajectory.md, "Cost per state").
  std::optional<Model> payload_model;
  VecX qd_max;                     // the joint velocity limits
  std::vector<std::string> notes;  // the assumptions applied to every state
  // The checked points of the robot's link shapes (the whole arm, issue #26), after the tip,
  // the points of interest and the leading point, named "LINK:POINT".
  LinkPointPlan links;
};

/// One state's speed limit (a cell controller's): the request's points at (q, qd).
struct StateSpeedLimit {
  TrajectorySample sample;  // segment and step 0, t_s 0
  double max_ratio = 0.0;
  double scaling = 1.0;         // min(1, 1 / max_ratio); 0 where no contact is permitted
  std::optional<int> limiting;  // the point with the largest ratio; empty: nothing moves
  double joint_scaling = 1.0;   // min(1, 1 / sample.joint_velocity_ratio)
  LinkPointsAtState links;      // scratch of the links' points
};

/// Throws InvalidInput naming the field: a bad payload, point or region, no default region, or a
/// robot without velocity limits (the parts of validate_trajectory that are not waypoints).
void validate_speed_limit_setup(const Model& model, const TrajectoryRequest& setup);

/// Validates the setup and plans its points.
SpeedLimitPlan plan_speed_limit(const Model& model, const TrajectoryRequest& setup);

/// The speed limit at (q, qd). Throws InvalidInput naming `q_field` or `qd_field` for a q of the
/// wrong size, not finite or outside the joint limits, a qd of the wrong size or not finite, or
/// a speed that is not finite. Reuses `out`'s storage: no allocation once `out` has been used.
void speed_limit_at(const Model& model, Workspace& ws, const TrajectoryRequest& setup,
                    const SpeedLimitPlan& plan, const Eigen::Ref<const VecX>& q,
                    const Eigen::Ref<const VecX>& qd, StateSpeedLimit& out,
                    const char* q_field = "q", const char* qd_field = "qd");

/// Throws InvalidInput naming the waypoint and field: fewer than 2 or more than
/// kMaxTrajectoryWaypoints waypoints, non-increasing or non-finite time stamps, a q or qd of the
/// wrong size or not finite, a q outside the joint limits, qd at some waypoints only, a
/// resolution outside [0, kMaxTrajectoryResolution], more than kMaxTrajectorySamples samples,
/// a bad payload, point or region, no default region, or a robot without velocity limits.
void validate_trajectory(const Model& model, const TrajectoryRequest& request);

/// The trajectory re-checked from scratch at kVerificationFactor sub-intervals per checked
/// interval: (resolution + 1) * kVerificationFactor + 1 samples per segment, every point and
/// limit; the checked samples are among them. Validates `request` first (validate_trajectory).
/// Throws Cancelled once `cancel` is set (read at every sample).
TrajectoryVerification verify_trajectory(const Model& model, Workspace& ws,
                                         const TrajectoryRequest& request,
                                         const std::atomic<bool>* cancel = nullptr);

/// Validates, checks every sample (see the file comment) and re-checks between them
/// (verify_trajectory). Throws Cancelled once `cancel` is set (read at every sample).
TrajectoryCheck check_trajectory(const Model& model, Workspace& ws,
                                 const TrajectoryRequest& request,
                                 const std::atomic<bool>* cancel = nullptr);

/// The same path with new time stamps: each segment's duration is multiplied by
/// max(1, its largest ratio of speed to permitted speed and of joint velocity to limit), plus a
/// margin of 8 ulps of the last time stamp relative to the segment's duration so that rounding of
/// the new time stamps cannot leave a ratio above 1. The result is checked again from scratch;
/// a segment still above 1 (given joint velocities, whose direction changes inside a segment when
/// its ends are scaled differently) is stretched again, up to 8 passes (`converged` says whether
/// every ratio ended at or below 1). The result is then re-checked between its samples
/// (verify_trajectory; `warning` says by how much it exceeds a limit there). Segments within every
/// limit keep their durations, so an already slow trajectory comes back unchanged. Given joint
/// velocities are divided by the larger factor of the waypoint's two segments. Empty where a moving
/// point meets a region that permits no contact (no retiming helps). `check` must be
/// check_trajectory(model, ws, request). Accelerations are not bounded: see docs/trajectory.md.
/// Throws Cancelled once `cancel` is set (read at every sample of every pass).
std::optional<RetimedTrajectory> retime_trajectory(const Model& model, Workspace& ws,
                                                   const TrajectoryRequest& request,
                                                   const TrajectoryCheck& check,
                                                   const std::atomic<bool>* cancel = nullptr);

}  // namespace safetymap::engine
