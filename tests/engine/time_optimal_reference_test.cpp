// The time-optimal timing against an independent solver of the same discretised problem (issue
// #25: "where joint limits alone bind, it equals an independent brute-force integration to 1e-6").
//
// The discrete problem (docs/trajectory.md, "Time-optimal timing"): grid s_i = s_0 + i delta,
// i = 0..N, x_i = s-dot^2 at s_i, x_0 = x_N = 0, u_i = (x_{i+1} - x_i) / (2 delta) on interval i;
//   x_i <= X_i = min_j (v_j / |q_j'(s_i)|)^2                                  (joint velocity)
//   |q_j'(s_i) u_i + q_j''(s_i) x_i| <= a_j, |q_j'(s_{i+1}) u_i + q_j''(s_{i+1}) x_{i+1}| <= a_j
// and the duration T(x) = sum_i 2 delta / (sqrt(x_i) + sqrt(x_{i+1})).
//
// Why the reference's answer is the optimum. The feasible set F of sequences x is a convex
// polytope (every row is linear in x) holding x = 0. Let L_i be the x_i of feasible prefixes
// (reachable from rest) and K_i those of feasible suffixes (brought to rest): both are intervals
// [0, l_i] and [0, k_i] (projections of convex sets holding 0), and x_i is the i-th entry of
// some sequence of F exactly when it lies in L_i and K_i (join the prefix and the suffix). So
// z_i = min(l_i, k_i) bounds x_i for every x in F. When z itself is in F (checked below, every
// row and bound at z), it is the greatest element of F; T is strictly decreasing in every x_i,
// so z is the unique minimiser of T over F: the discrete optimum, duration and s-dot at every
// grid point. No rows, code or LP of the solver are shared: the rows are written in
// (x_i, x_{i+1}), l and k come from a forward and a backward pass, each step the largest value
// of one variable for which the other's interval (from every row) is not empty, by bisection.
//
// The ISO rows are left out of the reference: z is shown to satisfy them (speed_limit_at at
// q'(s_i) sqrt(z_i), every ratio at most 1), so z is also the greatest element of the problem
// with them. The solver's re-check between the grid points tightens intervals on some paths and
// solves again: the equality is tested where it makes one pass (checked), so that its problem is
// the one above; where it tightens, its problem is a subset, never faster, slower by O(1 / N^2).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <limits>
#include <sstream>

#include <unistd.h>

#include "core/common/json.hpp"
#include "core/model/urdf_loader.hpp"
#include "engine/time_optimal.hpp"
#include "tests/support/cli_run.hpp"
#include "tests/support/shipped_robots.hpp"

namespace safetymap::engine {
namespace {

using safetymap::testing::run_cli;
using safetymap::testing::shipped_model;

constexpr double kInfinity = std::numeric_limits<double>::infinity();

VecX vec(std::initializer_list<double> values) {
  VecX v(static_cast<Eigen::Index>(values.size()));
  Eigen::Index i = 0;
  for (double x : values) v[i++] = x;
  return v;
}

// The planar two-link arm of time_optimal_test.cpp: 1 g point masses, so its permitted speeds
// are far above its joint velocity limits (1 and 1.5 rad/s).
const char* const kLightArmUrdf =
    "<robot name='light'><link name='base'/>"
    "<joint name='j1' type='revolute'><parent link='base'/><child link='l1'/><axis xyz='0 0 "
    "1'/><limit lower='-3' upper='3' effort='1' velocity='1'/></joint>"
    "<link name='l1'><inertial><origin xyz='0.4 0 0'/><mass value='0.001'/><inertia ixx='0' "
    "ixy='0' ixz='0' iyy='0' iyz='0' izz='0'/></inertial></link>"
    "<joint name='j2' type='revolute'><parent link='l1'/><child link='l2'/><origin xyz='0.4 0 "
    "0'/><axis xyz='0 0 1'/><limit lower='-3' upper='3' effort='1' velocity='1.5'/></joint>"
    "<link name='l2'><inertial><origin xyz='0.3 0 0'/><mass value='0.001'/><inertia ixx='0' "
    "ixy='0' ixz='0' iyy='0' iyz='0' izz='0'/></inertial></link>"
    "<joint name='jt' type='fixed'><parent link='l2'/><child link='tip'/><origin xyz='0.3 0 "
    "0'/></joint><link name='tip'/></robot>";

struct PathCase {
  std::string name;
  std::vector<std::pair<double, VecX>> waypoints;
  VecX acceleration;
  std::string region;
};

TimeOptimalRequest request_of(const PathCase& c, int grid) {
  TimeOptimalRequest r;
  for (const auto& [t, q] : c.waypoints) r.path.waypoints.push_back({t, q, std::nullopt});
  r.path.iso.regions = {c.region};
  r.path.iso.contact = ContactType::kTransient;
  r.acceleration_limits = c.acceleration;
  r.grid_points = grid;
  return r;
}

// alpha x_i + beta x_{i+1} <= gamma.
struct PairRow {
  double alpha = 0.0, beta = 0.0, gamma = 0.0;
};

// The discrete problem of the file comment and its greatest element z.
struct ReferenceTiming {
  int grid = 0;
  double delta = 0.0;
  std::vector<double> cap;                 // X_i
  std::vector<std::vector<PairRow>> rows;  // per interval, both signs
  std::vector<double> reachable, controllable, z;
  double duration_s = 0.0;
  double worst_row_excess = 0.0;  // max over rows at z of (lhs - gamma) / gamma
  double worst_cap_excess = 0.0;  // max of z_i / X_i - 1
};

// The interval [lo, hi] of `free` with every row satisfied at the other variable `fixed`;
// `free_is_next` says which of the pair `free` is. Empty when lo > hi.
std::pair<double, double> free_interval(const std::vector<PairRow>& rows, double fixed,
                                        bool free_is_next, double lo, double hi) {
  for (const PairRow& row : rows) {
    const double coefficient = free_is_next ? row.beta : row.alpha;
    const double rest = row.gamma - (free_is_next ? row.alpha : row.beta) * fixed;
    if (coefficient > 0.0) {
      hi = std::min(hi, rest / coefficient);
    } else if (coefficient < 0.0) {
      lo = std::max(lo, rest / coefficient);
    } else if (rest < 0.0) {
      return {1.0, 0.0};
    }
  }
  return {lo, hi};
}

// The largest v in [0, cap] with feasible(v), feasible(0) true and the feasible set an interval.
template <class Feasible>
double largest_feasible(double cap, Feasible feasible) {
  double lo = 0.0, hi = cap;
  if (!std::isfinite(hi)) {
    hi = 1.0;
    for (int k = 0; k < 1000 && feasible(hi); ++k) hi *= 2.0;
  }
  if (feasible(hi)) return hi;
  for (int k = 0; k < 200 && hi - lo > 1e-15 * hi; ++k) {
    const double mid = 0.5 * (lo + hi);
    (feasible(mid) ? lo : hi) = mid;
  }
  return lo;
}

ReferenceTiming reference_timing(const Model& model, const TimeOptimalRequest& r) {
  const JointSpline spline = path_spline(r.path.waypoints);
  const int n = model.dof(), N = r.grid_points;
  const VecX v = model.velocity_limits();
  ReferenceTiming out;
  out.grid = N;
  const double s0 = spline.front(), s1 = spline.back();
  out.delta = (s1 - s0) / N;
  const double two_delta = 2.0 * out.delta;
  std::vector<VecX> d1(static_cast<std::size_t>(N) + 1, VecX(n)), d2 = d1;
  VecX q(n);
  out.cap.assign(d1.size(), kInfinity);
  for (int i = 0; i <= N; ++i) {
    const auto k = static_cast<std::size_t>(i);
    spline.evaluate(i == N ? s1 : s0 + i * out.delta, q, d1[k], d2[k]);
    for (int j = 0; j < n; ++j) {
      if (d1[k][j] != 0.0) out.cap[k] = std::min(out.cap[k], std::pow(v[j] / d1[k][j], 2));
    }
  }
  // Rows times 2 delta: start p0 (x' - x) + 2 delta c0 x, end p1 (x' - x) + 2 delta c1 x'.
  out.rows.resize(static_cast<std::size_t>(N));
  for (std::size_t i = 0; i < out.rows.size(); ++i) {
    for (int j = 0; j < n; ++j) {
      const double limit = two_delta * r.acceleration_limits[j];
      const double p0 = d1[i][j], c0 = d2[i][j], p1 = d1[i + 1][j], c1 = d2[i + 1][j];
      for (double sign : {1.0, -1.0}) {
        out.rows[i].push_back({sign * (two_delta * c0 - p0), sign * p0, limit});
        out.rows[i].push_back({sign * -p1, sign * (p1 + two_delta * c1), limit});
      }
    }
  }
  const auto points = static_cast<std::size_t>(N) + 1;
  out.reachable.assign(points, 0.0);
  for (std::size_t i = 0; i + 1 < points; ++i) {
    const double previous = out.reachable[i];
    out.reachable[i + 1] = largest_feasible(out.cap[i + 1], [&](double next) {
      const auto [lo, hi] = free_interval(out.rows[i], next, false, 0.0, previous);
      return lo <= hi;
    });
  }
  out.controllable.assign(points, 0.0);
  for (std::size_t i = points - 1; i-- > 0;) {
    const double next_max = out.controllable[i + 1];
    out.controllable[i] = largest_feasible(out.cap[i], [&](double x) {
      const auto [lo, hi] = free_interval(out.rows[i], x, true, 0.0, next_max);
      return lo <= hi;
    });
  }
  out.z.resize(points);
  for (std::size_t i = 0; i < points; ++i) {
    out.z[i] = std::min(out.reachable[i], out.controllable[i]);
    out.worst_cap_excess = std::max(out.worst_cap_excess, out.z[i] / out.cap[i] - 1.0);
  }
  for (std::size_t i = 0; i + 1 < points; ++i) {
    for (const PairRow& row : out.rows[i]) {
      const double lhs = row.alpha * out.z[i] + row.beta * out.z[i + 1];
      out.worst_row_excess = std::max(out.worst_row_excess, (lhs - row.gamma) / row.gamma);
    }
    out.duration_s += two_delta / (std::sqrt(out.z[i]) + std::sqrt(out.z[i + 1]));
  }
  return out;
}

// The largest ISO ratio at the grid points with s-dot = sqrt(z_i).
double iso_ratio_at(const Model& model, const TimeOptimalRequest& r, const ReferenceTiming& ref) {
  const JointSpline spline = path_spline(r.path.waypoints);
  const SpeedLimitPlan plan = plan_speed_limit(model, r.path);
  Workspace ws(model);
  StateSpeedLimit state;
  const int n = model.dof();
  VecX q(n), dq(n), ddq(n);
  double worst = 0.0;
  for (int i = 0; i <= ref.grid; ++i) {
    spline.evaluate(i == ref.grid ? spline.back() : spline.front() + i * ref.delta, q, dq, ddq);
    const VecX qd = dq * std::sqrt(ref.z[static_cast<std::size_t>(i)]);
    speed_limit_at(model, ws, r.path, plan, q, qd, state);
    worst = std::max(worst, state.max_ratio);
  }
  return worst;
}

// Paths where the solver makes one pass at every grid below: three waypoints give a parabola
// per joint (q' linear, q'' constant), so with x linear in s every acceleration row is linear
// in s on an interval and holds between its ends; the joint whose velocity binds moves linearly
// (q' constant), so its bound holds between the grid points too.
std::vector<PathCase> one_pass_paths() {
  return {
      {"light arm",  // joint 1's velocity and both joints' accelerations bind
       {{0.0, vec({0.0, 0.2})}, {1.0, vec({0.8, 0.9})}, {2.0, vec({1.6, 0.4})}},
       vec({2.0, 3.0}),
       "chest"},
      {"puma560",  // joint1's velocity and acceleration bind
       {{0.0, vec({0.0, 0.3, -0.5, 0.0, 0.4, 0.0})},
        {1.0, vec({1.2, 0.5, -0.8, 0.3, 0.2, 0.2})},
        {2.0, vec({2.4, 0.4, -0.9, 0.9, 0.3, 0.1})}},
       VecX::Constant(6, 3.0),
       "hand_fingers"},
      {"puma560",  // accelerations alone bind
       {{0.0, vec({0.0, 0.3, -0.5, 0.0, 0.4, 0.0})},
        {1.0, vec({0.5, 0.5, -0.8, 0.3, 0.2, 0.2})},
        {2.0, vec({1.0, 0.4, -0.9, 0.9, 0.3, 0.1})}},
       VecX::Constant(6, 1.0),
       "hand_fingers"},
  };
}

// Paths where the re-check tightens some intervals (a joint velocity binds where |q_j'| varies,
// so the bound at the grid points is exceeded between them by O(delta^2)): the light arm's path
// of time_optimal_test.cpp and another.
std::vector<PathCase> tightened_paths() {
  return {
      {"light arm",
       {{0.0, vec({0.0, 0.2})},
        {0.5, vec({0.4, 0.9})},
        {1.0, vec({1.1, 0.6})},
        {1.6, vec({1.3, -0.4})},
        {2.0, vec({0.9, -0.8})}},
       vec({2.0, 3.0}),
       "chest"},
      {"light arm",
       {{0.0, vec({0.0, -0.5})}, {0.7, vec({1.0, 0.3})}, {2.0, vec({1.2, 1.5})}},
       vec({1.5, 2.0}),
       "chest"},
  };
}

const Model& light_arm() {
  static const Model light = load_urdf_string(kLightArmUrdf);
  return light;
}

const Model& model_of(const PathCase& c) {
  return c.name == "light arm" ? light_arm() : shipped_model("puma560");
}

double peak_sdot(const ReferenceTiming& ref) {
  double peak = 0.0;
  for (double z : ref.z) peak = std::max(peak, std::sqrt(z));
  return peak;
}

// The solver's problem holds no ISO row and no tightening that would change the reference's.
void expect_joint_limits_alone(const TimeOptimalTrajectory& solved) {
  EXPECT_TRUE(solved.converged);
  for (const LimitingStretch& l : solved.limiting) {
    EXPECT_NE(l.limit, TimeOptimalLimit::kPointSpeed) << "ISO binds: not joint limits alone";
  }
}

// z is in the feasible set (to rounding), so it is the discrete optimum, and the ISO rows hold
// at it.
void expect_reference_is_optimal(const Model& model, const TimeOptimalRequest& request,
                                 const ReferenceTiming& ref) {
  EXPECT_LE(ref.worst_row_excess, 1e-12);
  EXPECT_LE(ref.worst_cap_excess, 1e-12);
  EXPECT_LE(iso_ratio_at(model, request, ref), 1.0);
}

TEST(TimeOptimalReference, EqualsTheDiscreteOptimumWhereJointLimitsAloneBind) {
  for (const PathCase& c : one_pass_paths()) {
    const Model& model = model_of(c);
    for (int grid : {250, 1000, 4000}) {
      SCOPED_TRACE(c.name + ", N = " + std::to_string(grid));
      const TimeOptimalRequest request = request_of(c, grid);
      Workspace ws(model);
      const TimeOptimalTrajectory solved = time_optimal_trajectory(model, ws, request);
      expect_joint_limits_alone(solved);
      EXPECT_EQ(solved.passes, 1);
      const ReferenceTiming ref = reference_timing(model, request);
      expect_reference_is_optimal(model, request, ref);
      ASSERT_EQ(solved.grid.size(), ref.z.size());
      double worst_sdot = 0.0;
      for (std::size_t i = 0; i < ref.z.size(); ++i) {
        worst_sdot = std::max(worst_sdot, std::abs(solved.grid[i].sdot - std::sqrt(ref.z[i])));
      }
      const double relative = std::abs(solved.duration_s - ref.duration_s) / ref.duration_s;
      std::cout << std::setprecision(12) << c.name << ", N = " << grid << ": " << solved.duration_s
                << " s against " << ref.duration_s << " s, relative difference " << relative
                << "; s-dot at most " << worst_sdot << " apart (peak " << peak_sdot(ref)
                << "); rows at z exceed by " << ref.worst_row_excess << "\n";
      EXPECT_LE(relative, 1e-6);
      EXPECT_LE(worst_sdot, 1e-6 * peak_sdot(ref));
    }
  }
}

// Tightening only takes feasible sequences away, so the solver is never faster than the
// reference; each tightened bound is off by the curvature of the limit over an interval,
// O(1 / N^2), and so is the duration.
TEST(TimeOptimalReference, TightenedPassesAreSlowerBySecondOrderInN) {
  for (const PathCase& c : tightened_paths()) {
    const Model& model = model_of(c);
    double previous = kInfinity;
    for (int grid : {250, 1000, 4000}) {
      SCOPED_TRACE(c.name + ", N = " + std::to_string(grid));
      const TimeOptimalRequest request = request_of(c, grid);
      Workspace ws(model);
      const TimeOptimalTrajectory solved = time_optimal_trajectory(model, ws, request);
      expect_joint_limits_alone(solved);
      EXPECT_GT(solved.passes, 1);
      const ReferenceTiming ref = reference_timing(model, request);
      expect_reference_is_optimal(model, request, ref);
      const double relative = (solved.duration_s - ref.duration_s) / ref.duration_s;
      std::cout << std::setprecision(12) << c.name << ", N = " << grid << ": " << solved.passes
                << " solves, " << solved.tightened_intervals << " tightened, " << solved.duration_s
                << " s against " << ref.duration_s << " s, slower by " << relative
                << " (N^2 times that: " << relative * grid * grid << ")\n";
      EXPECT_GE(relative, -1e-12);
      EXPECT_LT(relative, previous);
      EXPECT_LE(relative, 2.0 / (static_cast<double>(grid) * grid));
      previous = relative;
    }
  }
}

// The CLI's `local check-trajectory --time-optimal` on a CSV: its duration and its grid's
// s-dot equal the reference's.
TEST(TimeOptimalReference, CliTimingEqualsTheReference) {
  const std::string dir =
      ::testing::TempDir() + "time_optimal_reference_" + std::to_string(::getpid()) + "/";
  std::filesystem::create_directories(dir);
  const std::string light_urdf = dir + "light.urdf";
  std::ofstream(light_urdf) << kLightArmUrdf;
  int index = 0;
  for (const PathCase& c : one_pass_paths()) {
    SCOPED_TRACE(c.name + " path " + std::to_string(index));
    const std::string csv = dir + "path" + std::to_string(index++) + ".csv";
    {
      std::ofstream out(csv);
      out << std::setprecision(17) << "t";
      for (Eigen::Index j = 0; j < c.acceleration.size(); ++j) out << ",q" << j + 1;
      out << "\n";
      for (const auto& [t, q] : c.waypoints) {
        out << t;
        for (Eigen::Index j = 0; j < q.size(); ++j) out << "," << q[j];
        out << "\n";
      }
    }
    std::ostringstream limits;
    limits << std::setprecision(17);
    for (Eigen::Index j = 0; j < c.acceleration.size(); ++j) {
      limits << (j > 0 ? "," : "") << c.acceleration[j];
    }
    const std::string urdf = c.name == "light arm"
                                 ? light_urdf
                                 : std::string(SAFETYMAP_SOURCE_DIR) + "/robots/puma560.urdf";
    const int grid = 1000;
    const safetymap::testing::CliRun run =
        run_cli("local check-trajectory --urdf " + urdf + " --trajectory " + csv + " --region " +
                c.region + " --time-optimal --grid " + std::to_string(grid) +
                " --acceleration-limits " + limits.str() + " --json");
    ASSERT_EQ(run.status, 0) << run.err;
    const Json reply = parse_json(run.out, "the CLI's reply");
    const Json& timing = reply.at("time_optimal");
    EXPECT_EQ(timing.at("passes").get<int>(), 1);
    const ReferenceTiming ref = reference_timing(model_of(c), request_of(c, grid));
    const double duration = timing.at("duration_s").get<double>();
    const double relative = std::abs(duration - ref.duration_s) / ref.duration_s;
    ASSERT_EQ(timing.at("grid").size(), ref.z.size());
    double worst_sdot = 0.0;
    for (std::size_t i = 0; i < ref.z.size(); ++i) {
      const double sdot = timing.at("grid").at(i).at("sdot").get<double>();
      worst_sdot = std::max(worst_sdot, std::abs(sdot - std::sqrt(ref.z[i])));
    }
    std::cout << std::setprecision(12) << "CLI, " << c.name << ", N = " << grid << ": " << duration
              << " s against " << ref.duration_s << " s, relative difference " << relative
              << "; s-dot at most " << worst_sdot << " apart\n";
    EXPECT_LE(relative, 1e-6);
    EXPECT_LE(worst_sdot, 1e-6 * peak_sdot(ref));
  }
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace safetymap::engine
