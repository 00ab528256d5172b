#pragma once
// The fastest safe timing of a joint path (docs/trajectory.md, "Time-optimal timing"):
// time-optimal path parameterisation by reachability analysis (Pham and Pham 2018) under joint
// velocity, joint acceleration and ISO/TS 15066 limits, verified between the grid points.
//
// The path q(s), s the input time, is the C2 not-a-knot cubic spline through the waypoints (as
// scipy's CubicSpline defines it), or the cubic Hermite spline with given joint velocities. On
// N + 1 grid points uniform in s, with x = s-dot^2 and u = s-ddot constant per interval
// (x_{i+1} = x_i + 2 delta u_i), rest to rest (x_0 = x_N = 0):
// - joint velocity: x_i <= (v_j / |q_j'(s_i)|)^2;
// - ISO/TS 15066 at every checked point P: x_i <= (v_perm(u_P) / |J_P q'(s_i)|)^2;
// - joint acceleration |q_j' u + q_j'' x| <= a_j, held at both ends of each interval.
#include <atomic>
#include <cstddef>
#include <string>
#include <vector>

#include "engine/trajectory.hpp"

namespace safetymap::engine {

inline constexpr int kDefaultTimeOptimalGrid = 1'000;  // grid intervals N
inline constexpr int kMaxTimeOptimalGrid = 200'000;
inline constexpr double kDefaultOutputPeriodS = 0.001;
inline constexpr double kMinOutputPeriodS = 1e-6;
inline constexpr std::size_t kMaxTimeOptimalSamples = 10'000'000;
/// The re-check samples every grid interval at this many sub-intervals.
inline constexpr int kVerificationFactor = 8;
/// A verified ratio above 1 + this tightens its interval and solves again.
inline constexpr double kVerificationTolerance = 1e-9;
inline constexpr int kMaxTimeOptimalPasses = 8;
inline constexpr int kMaxTimeOptimalThreads = 256;
/// The states (grid points and re-check samples) a thread evaluates at least: below, fewer threads.
inline constexpr std::size_t kMinStatesPerThread = 512;

/// A piecewise cubic joint path q(s) through knots s_0 < ... < s_K, C1 at the knots (C2 for
/// the not-a-knot spline).
class JointSpline {
 public:
  /// scipy's CubicSpline(s, q) with its default not-a-knot ends: 2 knots give the straight line,
  /// 3 the parabola through them. Every q_k has the same size; knots strictly increasing.
  static JointSpline not_a_knot(const std::vector<double>& s, const std::vector<VecX>& q);
  /// The cubic Hermite spline through (s_k, q_k) with slopes dq_k. Both throw InvalidInput for
  /// fewer than 2 knots or a count of positions (or slopes) other than the knots'.
  static JointSpline hermite(const std::vector<double>& s, const std::vector<VecX>& q,
                             const std::vector<VecX>& dq);

  int dof() const { return static_cast<int>(c0_.rows()); }
  double front() const { return knots_.front(); }
  double back() const { return knots_.back(); }
  /// q(s), q'(s), q''(s); s is clamped to [front, back]. Allocates nothing.
  void evaluate(double s, Eigen::Ref<VecX> q, Eigen::Ref<VecX> dq, Eigen::Ref<VecX> ddq) const;

 private:
  static JointSpline from_slopes(const std::vector<double>& s, const std::vector<VecX>& q,
                                 const MatX& slopes);
  std::vector<double> knots_;
  MatX c0_, c1_, c2_, c3_;  // per segment k (column): q = c0 + c1 h + c2 h^2 + c3 h^3
};

/// The spline of a request's waypoints: Hermite when joint velocities are given.
JointSpline path_spline(const std::vector<TrajectoryWaypoint>& waypoints);

struct TimeOptimalRequest {
  TrajectoryRequest path;    // waypoints, payload, points, regions; resolution is not used
  VecX acceleration_limits;  // per joint, rad/s^2 or m/s^2, positive and finite
  int grid_points = kDefaultTimeOptimalGrid;  // N: intervals of the grid
  double output_period_s = kDefaultOutputPeriodS;
  std::size_t max_output_samples = kMaxTimeOptimalSamples;
  // Threads that evaluate the states, the calling one included (0: every core); the result does
  // not depend on it.
  int threads = 0;
};

enum class TimeOptimalLimit { kJointVelocity, kJointAcceleration, kPointSpeed };

/// Where one constraint holds the timing back, over grid intervals [first, last].
struct LimitingStretch {
  int first_interval = 0;
  int last_interval = 0;
  double s_begin = 0.0, s_end = 0.0;
  double t_begin = 0.0, t_end = 0.0;
  TimeOptimalLimit limit = TimeOptimalLimit::kJointVelocity;
  int joint = -1;   // velocity and acceleration limits
  int point = -1;   // point speeds: index into point_names
  int region = -1;  // into regions[point]
};

struct TimeOptimalGridPoint {
  double s = 0.0;
  double t_s = 0.0;
  double sdot = 0.0;
  double sddot = 0.0;  // of the interval that starts here (the last one's at s_N)
};

struct TimeOptimalTrajectory {
  std::vector<std::string> point_names;           // tip, points of interest, leading point
  std::vector<std::vector<std::string>> regions;  // compared regions, per point
  bool hermite = false;                           // the path is the Hermite spline
  double duration_s = 0.0;
  bool converged = false;  // every verified ratio at or below 1 + kVerificationTolerance
  int passes = 0;          // solves (1 + re-solves after tightening)
  int tightened_intervals = 0;
  double verified_max_ratio = 0.0;  // ISO/TS 15066, over every point
  double verified_joint_velocity_ratio = 0.0;
  double verified_joint_acceleration_ratio = 0.0;
  std::vector<TimeOptimalGridPoint> grid;
  // The timed trajectory every output_period_s from the first waypoint's time, and at its end:
  // one column per sample.
  std::vector<double> sample_t_s;
  MatX sample_q, sample_qd, sample_qdd;
  std::vector<LimitingStretch> limiting;
  std::vector<std::string> warnings;  // the path used, the assumptions applied, non-convergence
  // Per grid point (column) and checked point (row), before the re-check's tightening: the
  // point's speed at s-dot = 1, |J_P q'(s_i)|, and its permitted speed (NaN where it does not
  // move); and min_j v_j / |q_j'(s_i)|, the joint velocities' bound on s-dot (infinity where no
  // joint moves).
  MatX grid_speed_per_sdot_mps, grid_permitted_mps;
  std::vector<double> grid_joint_sdot_max;
};

/// Throws InvalidInput naming the field: every validate_trajectory error, acceleration limits of
/// the wrong size or not positive and finite, grid_points outside [2, kMaxTimeOptimalGrid], an
/// output period below kMinOutputPeriodS or not finite, threads outside [0,
/// kMaxTimeOptimalThreads].
void validate_time_optimal(const Model& model, const TimeOptimalRequest& request);

/// The states a timing on `grid_points` intervals evaluates: the N + 1 grid points and the
/// kVerificationFactor - 1 re-check samples inside each interval.
std::size_t time_optimal_states(int grid_points);

/// The threads time_optimal_trajectory uses for `states` states: `requested` (0: every core), and
/// no more than one per kMinStatesPerThread states.
int state_threads(int requested, std::size_t states);

/// The time-optimal timing (see the file comment). Throws InvalidInput when the spline leaves the
/// joint limits, when a moving point meets a region that permits no contact (naming the point,
/// the region and s), or when the samples would exceed max_output_samples; Cancelled once
/// `cancel` is set (read at every grid point of every pass).
TimeOptimalTrajectory time_optimal_trajectory(const Model& model, Workspace& ws,
                                              const TimeOptimalRequest& request,
                                              const std::atomic<bool>* cancel = nullptr);

}  // namespace safetymap::engine
