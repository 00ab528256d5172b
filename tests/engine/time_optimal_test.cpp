// The time-optimal timing: the spline against closed forms, the profile against the closed-form
// bang-cruise-bang duration (joint limits alone and a constant ISO bound), against an independent
// forward/backward integration, against uniform scaling, its convergence in N, the re-check of
// every limit between the grid points and every bad-input message.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <iomanip>
#include <limits>
#include <sstream>
#include <thread>

#include "core/model/urdf_loader.hpp"
#include "core/model/workspace.hpp"
#include "engine/query.hpp"
#include "engine/time_optimal.hpp"
#include "tests/support/error_of.hpp"
#include "tests/support/shipped_robots.hpp"

namespace safetymap::engine {
namespace {

using safetymap::testing::error_of;
using safetymap::testing::paper_payload;
using safetymap::testing::shipped_model;

VecX vec(std::initializer_list<double> values) {
  VecX v(static_cast<Eigen::Index>(values.size()));
  Eigen::Index i = 0;
  for (double x : values) v[i++] = x;
  return v;
}

// One prismatic joint along x carrying `mass_kg`, velocity limit `velocity`.
Model slider(double mass_kg, double velocity) {
  std::ostringstream x;
  x << "<robot name='slider'><link name='base'/>"
    << "<joint name='x' type='prismatic'><parent link='base'/><child link='carriage'/><axis "
       "xyz='1 0 0'/><limit lower='-5' upper='5' effort='1' velocity='"
    << velocity << "'/></joint><link name='carriage'><inertial><mass value='" << mass_kg
    << "'/><inertia ixx='0' ixy='0' ixz='0' iyy='0' iyz='0' izz='0'/></inertial></link></robot>";
  return load_urdf_string(x.str());
}

// A planar two-link arm with 1 g point masses: its permitted speeds are far above its joint
// velocity limits (1 and 1.5 rad/s), so joint limits alone bind.
Model light_arm() {
  std::ostringstream x;
  x << "<robot name='light'><link name='base'/>"
    << "<joint name='j1' type='revolute'><parent link='base'/><child link='l1'/><axis xyz='0 0 "
       "1'/><limit lower='-3' upper='3' effort='1' velocity='1'/></joint>"
    << "<link name='l1'><inertial><origin xyz='0.4 0 0'/><mass value='0.001'/><inertia ixx='0' "
       "ixy='0' ixz='0' iyy='0' iyz='0' izz='0'/></inertial></link>"
    << "<joint name='j2' type='revolute'><parent link='l1'/><child link='l2'/><origin xyz='0.4 0 "
       "0'/><axis xyz='0 0 1'/><limit lower='-3' upper='3' effort='1' velocity='1.5'/></joint>"
    << "<link name='l2'><inertial><origin xyz='0.3 0 0'/><mass value='0.001'/><inertia ixx='0' "
       "ixy='0' ixz='0' iyy='0' iyz='0' izz='0'/></inertial></link>"
    << "<joint name='jt' type='fixed'><parent link='l2'/><child link='tip'/><origin xyz='0.3 0 "
       "0'/></joint><link name='tip'/></robot>";
  return load_urdf_string(x.str());
}

TimeOptimalRequest request_of(std::vector<std::pair<double, VecX>> waypoints, VecX acceleration,
                              int grid = 1000, std::vector<std::string> regions = {"chest"}) {
  TimeOptimalRequest r;
  for (auto& [t, q] : waypoints) r.path.waypoints.push_back({t, std::move(q), std::nullopt});
  r.path.iso.regions = std::move(regions);
  r.path.iso.contact = ContactType::kTransient;
  r.acceleration_limits = std::move(acceleration);
  r.grid_points = grid;
  return r;
}

TimeOptimalTrajectory solve(const Model& model, const TimeOptimalRequest& r) {
  Workspace ws(model);
  return time_optimal_trajectory(model, ws, r);
}

// A smooth puma560 path with the paper's payload as a box, a tool point and the chest.
TimeOptimalRequest puma_request(int grid) {
  TimeOptimalRequest r = request_of({{0.0, vec({0.0, 0.3, -0.5, 0.0, 0.4, 0.0})},
                                     {0.6, vec({0.3, 0.4, -0.6, 0.2, 0.4, 0.1})},
                                     {1.2, vec({0.9, 0.6, -0.9, 0.5, 0.2, 0.4})},
                                     {2.0, vec({1.5, 0.8, -1.2, 0.9, -0.1, 0.8})}},
                                    VecX::Constant(6, 4.0), grid);
  r.path.payload = paper_payload("ignored");
  BoxShape box;
  box.centre_m = Vec3(0.0, 0.0, 0.1);
  box.half_extents_m = Vec3(0.2, 0.05, 0.1);
  r.path.payload->shape = PayloadShape{box};
  r.path.points.push_back({PointOfInterest{"tool", Vec3(0.0, 0.0, 0.15)}, {}});
  return r;
}

std::vector<VecX> columns(std::initializer_list<std::initializer_list<double>> rows) {
  std::vector<VecX> out;
  for (auto r : rows) out.push_back(vec(r));
  return out;
}

// ---- The spline ----

TEST(JointSpline, NotAKnotReproducesACubicExactly) {
  const std::vector<double> s{0.0, 0.3, 0.7, 1.5, 2.0, 2.2};
  auto cubic = [](double t) {
    return vec({1.0 - 2.0 * t + 0.5 * t * t + 0.7 * t * t * t, -0.3 * t * t * t + t});
  };
  auto d1 = [](double t) { return vec({-2.0 + t + 2.1 * t * t, -0.9 * t * t + 1.0}); };
  auto d2 = [](double t) { return vec({1.0 + 4.2 * t, -1.8 * t}); };
  std::vector<VecX> q;
  for (double t : s) q.push_back(cubic(t));
  const JointSpline spline = JointSpline::not_a_knot(s, q);
  VecX p(2), dp(2), ddp(2);
  for (int k = 0; k <= 220; ++k) {
    const double t = 0.01 * k;
    spline.evaluate(t, p, dp, ddp);
    EXPECT_LT((p - cubic(t)).norm(), 1e-12) << t;
    EXPECT_LT((dp - d1(t)).norm(), 1e-12) << t;
    EXPECT_LT((ddp - d2(t)).norm(), 1e-12) << t;
  }
}

TEST(JointSpline, TwoKnotsGiveTheLineAndThreeTheParabola) {
  VecX p(1), dp(1), ddp(1);
  const JointSpline line = JointSpline::not_a_knot({1.0, 3.0}, columns({{2.0}, {6.0}}));
  for (double t : {1.0, 1.7, 3.0}) {
    line.evaluate(t, p, dp, ddp);
    EXPECT_NEAR(p[0], 2.0 + 2.0 * (t - 1.0), 1e-14);
    EXPECT_NEAR(dp[0], 2.0, 1e-14);
    EXPECT_EQ(ddp[0], 0.0);
  }
  // y = 1 + 2 t - 3 t^2 through t = 0, 0.5, 2.
  auto y = [](double t) { return 1.0 + 2.0 * t - 3.0 * t * t; };
  const JointSpline parabola =
      JointSpline::not_a_knot({0.0, 0.5, 2.0}, columns({{y(0.0)}, {y(0.5)}, {y(2.0)}}));
  for (double t : {0.0, 0.25, 0.5, 1.3, 2.0}) {
    parabola.evaluate(t, p, dp, ddp);
    EXPECT_NEAR(p[0], y(t), 1e-13) << t;
    EXPECT_NEAR(dp[0], 2.0 - 6.0 * t, 1e-13) << t;
    EXPECT_NEAR(ddp[0], -6.0, 1e-13) << t;
  }
}

TEST(JointSpline, IsTwiceContinuousWithNotAKnotEnds) {
  const std::vector<double> s{0.0, 0.4, 0.5, 1.1, 1.9, 2.0, 2.8, 3.3};
  std::vector<VecX> q;
  for (std::size_t k = 0; k < s.size(); ++k) {
    q.push_back(vec({std::sin(1.7 * s[k]) + 0.1 * static_cast<double>(k % 3), std::cos(s[k])}));
  }
  const JointSpline spline = JointSpline::not_a_knot(s, q);
  VecX p(2), dp(2), ddp(2), pl(2), dpl(2), ddpl(2);
  // Third derivative per segment (q'' is linear on a segment).
  std::vector<VecX> third;
  for (std::size_t k = 0; k + 1 < s.size(); ++k) {
    spline.evaluate(s[k], p, dp, ddp);
    spline.evaluate(std::nextafter(s[k + 1], -1.0), pl, dpl, ddpl);
    third.push_back((ddpl - ddp) / (s[k + 1] - s[k]));
    EXPECT_LT((p - q[k]).norm(), 1e-15);
  }
  for (std::size_t k = 1; k + 1 < s.size(); ++k) {
    spline.evaluate(std::nextafter(s[k], -1.0), pl, dpl, ddpl);
    spline.evaluate(s[k], p, dp, ddp);
    EXPECT_LT((p - pl).norm(), 1e-12) << k;
    EXPECT_LT((dp - dpl).norm(), 1e-12) << k;
    EXPECT_LT((ddp - ddpl).norm(), 1e-12) << k;
  }
  // Not-a-knot: q''' continuous at the second and the second-to-last knots.
  EXPECT_LT((third[0] - third[1]).norm(), 1e-9);
  EXPECT_LT((third[third.size() - 2] - third.back()).norm(), 1e-9);
  EXPECT_GT((third[2] - third[3]).norm(), 1e-3);  // an interior knot is a real knot
  // Derivatives against central differences, h = 1e-6: truncation O(h^2), rounding 1e-10.
  const double h = 1e-6;
  for (double t : {0.2, 0.45, 0.8, 1.5, 2.4, 3.1}) {
    VecX a(2), b(2), da(2), db(2), unused(2);
    spline.evaluate(t + h, a, da, unused);
    spline.evaluate(t - h, b, db, unused);
    spline.evaluate(t, p, dp, ddp);
    EXPECT_LT((dp - (a - b) / (2 * h)).norm(), 1e-7) << t;
    EXPECT_LT((ddp - (da - db) / (2 * h)).norm(), 1e-7) << t;
  }
}

TEST(JointSpline, HermiteTakesTheGivenVelocities) {
  const std::vector<double> s{0.0, 1.0, 1.5};
  const std::vector<VecX> q = columns({{0.0, 1.0}, {0.5, 0.0}, {0.2, 0.3}});
  const std::vector<VecX> dq = columns({{0.0, 0.0}, {1.0, -2.0}, {0.0, 0.0}});
  const JointSpline spline = JointSpline::hermite(s, q, dq);
  VecX p(2), dp(2), ddp(2);
  for (std::size_t k = 0; k < s.size(); ++k) {
    spline.evaluate(s[k], p, dp, ddp);
    EXPECT_LT((p - q[k]).norm(), 1e-15);
    EXPECT_LT((dp - dq[k]).norm(), 1e-14);
  }
  TrajectoryWaypoint w0{0.0, q[0], dq[0]}, w1{1.0, q[1], dq[1]}, w2{1.5, q[2], dq[2]};
  const JointSpline same = path_spline({w0, w1, w2});
  VecX p2(2), dp2(2), ddp2(2);
  spline.evaluate(0.7, p, dp, ddp);
  same.evaluate(0.7, p2, dp2, ddp2);
  EXPECT_EQ(p, p2);
  EXPECT_EQ(ddp, ddp2);
}

TEST(JointSpline, NeedsTwoKnots) {
  EXPECT_EQ(error_of([] { JointSpline::not_a_knot({0.0}, columns({{1.0}})); }),
            "a spline needs at least 2 knots, with one position each");
  EXPECT_EQ(error_of([] {
              JointSpline::hermite({0.0, 1.0}, columns({{1.0}, {2.0}}), {});
            }),
            "a spline needs at least 2 knots, with one position and slope each");
}

// ---- The profile ----

TEST(TimeOptimal, OneJointLineIsBangCruiseBangUnderJointLimits) {
  // L = 1 m, v = 0.5 m/s, a = 1 m/s^2: T = L / v + v / a = 2.5 s; the switches at s = 0.125 and
  // 0.875 lie on the grid, so the discretised optimum is the continuous one.
  const Model m = slider(0.001, 0.5);
  for (int grid : {8, 1000}) {
    const TimeOptimalTrajectory r =
        solve(m, request_of({{0.0, vec({0.0})}, {1.0, vec({1.0})}}, vec({1.0}), grid));
    EXPECT_NEAR(r.duration_s, 2.5, 1e-12) << grid;
    EXPECT_TRUE(r.converged);
    EXPECT_EQ(r.passes, 1);
    EXPECT_LE(r.verified_joint_velocity_ratio, 1.0 + 1e-12);
    EXPECT_NEAR(r.verified_joint_acceleration_ratio, 1.0, 1e-12);
    ASSERT_EQ(r.limiting.size(), 3u);
    EXPECT_EQ(r.limiting[0].limit, TimeOptimalLimit::kJointAcceleration);
    EXPECT_EQ(r.limiting[1].limit, TimeOptimalLimit::kJointVelocity);
    EXPECT_EQ(r.limiting[2].limit, TimeOptimalLimit::kJointAcceleration);
    EXPECT_NEAR(r.limiting[0].s_end, 0.125, 1e-12);
    EXPECT_NEAR(r.limiting[0].t_end, 0.5, 1e-12);
    EXPECT_NEAR(r.limiting[2].s_begin, 0.875, 1e-12);
    EXPECT_NEAR(r.limiting[2].t_begin, 2.0, 1e-12);
    EXPECT_EQ(r.grid.front().sdot, 0.0);
    EXPECT_EQ(r.grid.back().sdot, 0.0);
    // The samples: q(t) in closed form, every period, and the end.
    EXPECT_EQ(r.sample_t_s.front(), 0.0);
    EXPECT_EQ(r.sample_t_s.back(), r.duration_s);
    for (std::size_t k = 0; k < r.sample_t_s.size(); ++k) {
      const double t = r.sample_t_s[k];
      if (k + 1 < r.sample_t_s.size()) {
        EXPECT_NEAR(t, 0.001 * static_cast<double>(k), 1e-12);
      }
      const double q = t < 0.5   ? 0.5 * t * t
                       : t < 2.0 ? 0.125 + 0.5 * (t - 0.5)
                                 : 1.0 - 0.5 * (2.5 - t) * (2.5 - t);
      const double qd = t < 0.5 ? t : t < 2.0 ? 0.5 : 2.5 - t;
      const auto c = static_cast<Eigen::Index>(k);
      EXPECT_NEAR(r.sample_q(0, c), q, 1e-9) << t;
      EXPECT_NEAR(r.sample_qd(0, c), qd, 1e-9) << t;
      EXPECT_LE(std::abs(r.sample_qdd(0, c)), 1.0 + 1e-9) << t;
    }
  }
}

TEST(TimeOptimal, OneJointLineUnderAConstantIsoBound) {
  // A 1 kg carriage moving along x: constant reflected mass and direction, so a constant
  // permitted speed V, far below the joint limit. With a = 4 V^2 the switches are at s = 0.125.
  const Model m = slider(1.0, 10.0);
  TrajectoryRequest check_request;
  check_request.waypoints = {{0.0, vec({0.0}), std::nullopt}, {1.0, vec({1.0}), std::nullopt}};
  check_request.iso.regions = {"chest"};
  Workspace ws(m);
  const TrajectoryCheck check = check_trajectory(m, ws, check_request);
  ASSERT_TRUE(check.samples[0].points[0].permitted_mps.has_value());
  const double v = *check.samples[0].points[0].permitted_mps;
  ASSERT_LT(v, 10.0);
  const TimeOptimalTrajectory r =
      solve(m, request_of({{0.0, vec({0.0})}, {1.0, vec({1.0})}}, vec({4.0 * v * v})));
  EXPECT_NEAR(r.duration_s, 1.0 / v + 1.0 / (4.0 * v), 1e-12 * r.duration_s);
  EXPECT_TRUE(r.converged);
  EXPECT_NEAR(r.verified_max_ratio, 1.0, 1e-12);
  ASSERT_EQ(r.limiting.size(), 3u);
  EXPECT_EQ(r.limiting[1].limit, TimeOptimalLimit::kPointSpeed);
  EXPECT_EQ(r.limiting[1].point, 0);
  EXPECT_EQ(r.point_names[0], "tip");
  EXPECT_EQ(r.regions[0][static_cast<std::size_t>(r.limiting[1].region)], "chest");
}

// An independent timing of the same path: Euler forward and backward integration on a fine grid,
// the acceleration limits held at one end of each step, capped by the velocity limit curve and by
// the largest x where the acceleration rows leave some s-ddot.
double brute_force_duration(const TimeOptimalRequest& r, const VecX& v_max, int steps) {
  const JointSpline spline = path_spline(r.path.waypoints);
  const double s0 = spline.front(), h = (spline.back() - s0) / steps;
  const int n = static_cast<int>(v_max.size());
  std::vector<VecX> d1(static_cast<std::size_t>(steps) + 1), d2(d1.size());
  std::vector<double> cap(d1.size());
  VecX q(n);
  for (int k = 0; k <= steps; ++k) {
    VecX a(n), b(n);
    spline.evaluate(s0 + k * h, q, a, b);
    double c = std::numeric_limits<double>::infinity();
    for (int j = 0; j < n; ++j) {
      if (a[j] != 0.0) c = std::min(c, std::pow(v_max[j] / a[j], 2));
      if (a[j] == 0.0 && b[j] != 0.0) c = std::min(c, r.acceleration_limits[j] / std::abs(b[j]));
      for (int i = 0; i < n; ++i) {  // u between joint j's and joint i's bounds
        if (a[j] == 0.0 || a[i] == 0.0) continue;
        // |a_j u + b_j x| <= A_j: u in [(-A_j - b_j x) / a_j, (A_j - b_j x) / a_j] for
        // a_j > 0 (swapped for a_j < 0); joint j's lower bound <= joint i's upper bound.
        const double coef = b[i] / a[i] - b[j] / a[j];
        const double rhs =
            r.acceleration_limits[i] / std::abs(a[i]) + r.acceleration_limits[j] / std::abs(a[j]);
        if (coef > 0.0) c = std::min(c, rhs / coef);
      }
    }
    d1[static_cast<std::size_t>(k)] = a;
    d2[static_cast<std::size_t>(k)] = b;
    cap[static_cast<std::size_t>(k)] = c;
  }
  auto u_range = [&](std::size_t k, double x, bool upper) {
    double best =
        upper ? std::numeric_limits<double>::infinity() : -std::numeric_limits<double>::infinity();
    for (int j = 0; j < n; ++j) {
      const double a = d1[k][j], b = d2[k][j], A = r.acceleration_limits[j];
      if (a == 0.0) continue;
      const double hi = ((a > 0 ? A : -A) - b * x) / a, lo = ((a > 0 ? -A : A) - b * x) / a;
      best = upper ? std::min(best, hi) : std::max(best, lo);
    }
    return best;
  };
  std::vector<double> forward(cap.size()), backward(cap.size());
  forward[0] = 0.0;
  for (std::size_t k = 0; k + 1 < cap.size(); ++k) {
    forward[k + 1] = std::min(cap[k + 1], forward[k] + 2 * h * u_range(k, forward[k], true));
  }
  backward.back() = 0.0;
  for (std::size_t k = cap.size() - 1; k > 0; --k) {
    backward[k - 1] = std::min(cap[k - 1], backward[k] - 2 * h * u_range(k, backward[k], false));
  }
  double t = 0.0;
  for (std::size_t k = 0; k + 1 < cap.size(); ++k) {
    const double a = std::sqrt(std::max(0.0, std::min(forward[k], backward[k])));
    const double b = std::sqrt(std::max(0.0, std::min(forward[k + 1], backward[k + 1])));
    t += 2 * h / (a + b);
  }
  return t;
}

TEST(TimeOptimal, EqualsAnIndependentIntegrationWhereJointLimitsAloneBind) {
  const Model arm = light_arm();
  auto request = [](int grid) {
    return request_of({{0.0, vec({0.0, 0.2})},
                       {0.5, vec({0.4, 0.9})},
                       {1.0, vec({1.1, 0.6})},
                       {1.6, vec({1.3, -0.4})},
                       {2.0, vec({0.9, -0.8})}},
                      vec({2.0, 3.0}), grid);
  };
  const double reference = brute_force_duration(request(1000), arm.velocity_limits(), 1 << 19);
  double previous_error = std::numeric_limits<double>::infinity();
  for (int grid : {250, 1000, 4000}) {
    const TimeOptimalTrajectory r = solve(arm, request(grid));
    EXPECT_TRUE(r.converged);
    for (const LimitingStretch& l : r.limiting) {
      EXPECT_NE(l.limit, TimeOptimalLimit::kPointSpeed) << "ISO binds: the test is not joint-only";
    }
    const double error = std::abs(r.duration_s - reference) / reference;
    std::cout << "grid " << grid << ": " << r.duration_s << " s against " << reference
              << " s, relative difference " << error << "\n";
    // First order in the grid (piecewise constant s-ddot held at both ends of each interval).
    EXPECT_LT(error, previous_error);
    EXPECT_LT(error, 2.0 / grid);
    previous_error = error;
  }
}

TEST(TimeOptimal, ConvergesInNAndHoldsEveryLimitBetweenTheGridPoints) {
  const Model& puma = shipped_model("puma560");
  std::vector<double> durations;
  for (int grid : {250, 500, 1000}) {
    const TimeOptimalTrajectory r = solve(puma, puma_request(grid));
    durations.push_back(r.duration_s);
    EXPECT_TRUE(r.converged) << grid;
    EXPECT_LE(r.verified_max_ratio, 1.0 + kVerificationTolerance);
    EXPECT_LE(r.verified_joint_velocity_ratio, 1.0 + kVerificationTolerance);
    EXPECT_LE(r.verified_joint_acceleration_ratio, 1.0 + kVerificationTolerance);
    EXPECT_EQ(r.point_names, (std::vector<std::string>{"tip", "tool", "leading"}));
    std::cout << std::setprecision(10) << "grid " << grid << ": duration " << r.duration_s << " s, "
              << r.passes << " solves, " << r.tightened_intervals << " tightened, ratios "
              << r.verified_max_ratio << " " << r.verified_joint_velocity_ratio << " "
              << r.verified_joint_acceleration_ratio << ", " << r.limiting.size() << " stretches\n";
    if (grid != 1000) continue;
    // The samples, independently: every limit at every sample (between the 8x re-check's
    // samples the ratios may exceed theirs by the curvature of the limit over 1/8 of an
    // interval: measured below 1e-12 here, tolerance 1e-6), and qd against central differences of q
    // (a C1 function with |q''| <= a: error at most a T / 2).
    const TimeOptimalRequest request = puma_request(grid);
    const SpeedLimitPlan plan = plan_speed_limit(puma, request.path);
    Workspace ws(puma);
    StateSpeedLimit state;
    double worst_iso = 0.0, worst_velocity = 0.0, worst_acceleration = 0.0;
    const VecX v_max = puma.velocity_limits();
    const std::size_t count = r.sample_t_s.size();
    for (std::size_t k = 0; k < count; ++k) {
      const auto c = static_cast<Eigen::Index>(k);
      speed_limit_at(puma, ws, request.path, plan, r.sample_q.col(c), r.sample_qd.col(c), state);
      worst_iso = std::max(worst_iso, state.max_ratio);
      for (int j = 0; j < 6; ++j) {
        worst_velocity = std::max(worst_velocity, std::abs(r.sample_qd(j, c)) / v_max[j]);
        worst_acceleration = std::max(worst_acceleration, std::abs(r.sample_qdd(j, c)) / 4.0);
      }
      if (k == 0 || k + 2 >= count) continue;
      const double period = r.sample_t_s[k + 1] - r.sample_t_s[k];
      const VecX difference = (r.sample_q.col(c + 1) - r.sample_q.col(c - 1)) / (2 * period);
      EXPECT_LE((difference - r.sample_qd.col(c)).cwiseAbs().maxCoeff(), 4.0 * period / 2 + 1e-9)
          << k;
    }
    std::cout << std::setprecision(12) << "samples: ISO " << worst_iso << ", joint velocity "
              << worst_velocity << ", joint acceleration " << worst_acceleration << "\n";
    EXPECT_LE(worst_iso, 1.0 + 1e-6);
    EXPECT_LE(worst_velocity, 1.0 + 1e-6);
    EXPECT_LE(worst_acceleration, 1.0 + 1e-6);
    EXPECT_EQ(r.sample_t_s.back(), r.grid.back().t_s);
  }
  const double d1 = std::abs(durations[1] - durations[0]),
               d2 = std::abs(durations[2] - durations[1]);
  EXPECT_LT(d2, d1);
  EXPECT_LT(d2 / durations[2], 1e-2);
}

// The verified ratios against a re-check from scratch of the returned timing: every state at
// kVerificationFactor sub-intervals per grid interval evaluated again by speed_limit_at at its own
// joint velocity (the solver evaluates each state once at s-dot = 1, takes those at the grid points
// from the grid's bounds and scales by s-dot). Equal to rounding: tolerance 1e-12 relative (x =
// s-dot^2 is rebuilt from the returned s-dot).
TEST(TimeOptimal, VerifiedRatiosEqualARecheckFromScratch) {
  const Model& puma = shipped_model("puma560");
  const TimeOptimalRequest request = puma_request(200);
  const TimeOptimalTrajectory r = solve(puma, request);
  ASSERT_TRUE(r.converged);
  const SpeedLimitPlan plan = plan_speed_limit(puma, request.path);
  const JointSpline spline = path_spline(request.path.waypoints);
  Workspace ws(puma);
  StateSpeedLimit state;
  VecX q(6), dq(6), ddq(6);
  const VecX v_max = puma.velocity_limits();
  double iso = 0.0, velocity = 0.0, acceleration = 0.0;
  const int N = request.grid_points;
  for (int i = 0; i < N; ++i) {
    const auto k = static_cast<std::size_t>(i);
    const double x0 = r.grid[k].sdot * r.grid[k].sdot, x1 = r.grid[k + 1].sdot * r.grid[k + 1].sdot;
    const double u = r.grid[k].sddot;
    for (int m = 0; m <= kVerificationFactor; ++m) {
      const double s = r.grid[k].s + (r.grid[k + 1].s - r.grid[k].s) * m / kVerificationFactor;
      const double x = std::max(0.0, x0 + (x1 - x0) * m / kVerificationFactor);
      spline.evaluate(s, q, dq, ddq);
      const VecX qd = dq * std::sqrt(x);
      speed_limit_at(puma, ws, request.path, plan, q, qd, state);
      iso = std::max(iso, state.max_ratio);
      for (int j = 0; j < 6; ++j) {
        velocity = std::max(velocity, std::abs(qd[j]) / v_max[j]);
        acceleration = std::max(acceleration, std::abs(dq[j] * u + ddq[j] * x) / 4.0);
      }
    }
  }
  std::cout << std::setprecision(17) << "re-check from scratch: ISO " << iso << " (solver "
            << r.verified_max_ratio << "), joint velocity " << velocity << " ("
            << r.verified_joint_velocity_ratio << "), joint acceleration " << acceleration << " ("
            << r.verified_joint_acceleration_ratio << ")\n";
  EXPECT_NEAR(iso, r.verified_max_ratio, 1e-12 * iso);
  EXPECT_NEAR(velocity, r.verified_joint_velocity_ratio, 1e-12 * velocity);
  EXPECT_NEAR(acceleration, r.verified_joint_acceleration_ratio, 1e-12 * acceleration);
}

// The solves after the first redo only the intervals whose bounds were tightened or whose inputs
// changed, the re-checks only the intervals whose profile changed. On a path that tightens, the
// returned profile stays one profile: every interval's s-ddot is (x_{i+1} - x_i) / (2 delta) of
// the returned s-dots (to the rounding of x = s-dot^2; measured 5e-15 of the largest
// |s-ddot|), and a second call on the same Workspace returns the same bits.
TEST(TimeOptimal, ResolvesAfterTighteningKeepOneConsistentProfile) {
  const Model& puma = shipped_model("puma560");
  const TimeOptimalRequest request = puma_request(200);
  Workspace ws(puma);
  const TimeOptimalTrajectory first = time_optimal_trajectory(puma, ws, request);
  const TimeOptimalTrajectory again = time_optimal_trajectory(puma, ws, request);
  ASSERT_TRUE(first.converged);
  EXPECT_GT(first.passes, 1);
  EXPECT_GT(first.tightened_intervals, 0);
  double peak = 0.0;
  for (const TimeOptimalGridPoint& g : first.grid) peak = std::max(peak, std::abs(g.sddot));
  ASSERT_GT(peak, 0.0);
  double worst = 0.0;
  for (std::size_t k = 0; k + 1 < first.grid.size(); ++k) {
    const TimeOptimalGridPoint& a = first.grid[k];
    const TimeOptimalGridPoint& b = first.grid[k + 1];
    const double from_sdot = (b.sdot * b.sdot - a.sdot * a.sdot) / (2.0 * (b.s - a.s));
    worst = std::max(worst, std::abs(a.sddot - from_sdot) / peak);
  }
  std::cout << first.passes << " solves, " << first.tightened_intervals
            << " tightened; largest s-ddot mismatch " << worst << " of the largest |s-ddot|\n";
  EXPECT_LT(worst, 1e-11);
  ASSERT_EQ(again.grid.size(), first.grid.size());
  for (std::size_t k = 0; k < first.grid.size(); ++k) {
    EXPECT_EQ(again.grid[k].sdot, first.grid[k].sdot) << k;
    EXPECT_EQ(again.grid[k].sddot, first.grid[k].sddot) << k;
  }
  EXPECT_EQ(again.duration_s, first.duration_s);
  EXPECT_EQ(again.passes, first.passes);
  EXPECT_EQ(again.verified_max_ratio, first.verified_max_ratio);
}

TEST(TimeOptimal, NeverSlowerThanUniformScalingOnTheSameLine) {
  // A straight joint-space line at constant speed through 9 waypoints: the spline is the line the
  // existing check interpolates, and its 8 segments at resolution 999 sample it at 1/8000 of its
  // length, where the time-optimal re-check at N = 1000 samples it too. Uniform scaling needs no
  // acceleration (the limits are 1e6 here) but does not start or stop: the time-optimal timing
  // starts and stops within one grid interval each, at most 2 / N of the duration.
  const Model& puma = shipped_model("puma560");
  const VecX a = vec({0.0, 0.3, -0.5, 0.0, 0.4, 0.0}), b = vec({1.2, 0.7, -1.1, 0.8, -0.2, 0.6});
  std::vector<std::pair<double, VecX>> waypoints;
  for (int k = 0; k <= 8; ++k) waypoints.push_back({0.25 * k, a + (b - a) * (k / 8.0)});
  TimeOptimalRequest r = request_of(waypoints, VecX::Constant(6, 1e6));
  r.path.payload = paper_payload("ignored");
  r.path.points.push_back({PointOfInterest{"tool", Vec3(0.0, 0.0, 0.15)}, {}});
  TrajectoryRequest check_request = r.path;
  check_request.resolution = 999;
  Workspace ws(puma);
  const TrajectoryCheck check = check_trajectory(puma, ws, check_request);
  // The uniform time scaling that brings the largest ratio to 1 (iso_scaling and joint_scaling
  // without their cap at 1).
  const double uniform = 2.0 * std::max(check.max_ratio, check.joint_velocity_ratio);
  const TimeOptimalTrajectory topp = time_optimal_trajectory(puma, ws, r);
  std::cout << "uniform scaling " << uniform << " s, time-optimal " << topp.duration_s << " s\n";
  EXPECT_TRUE(topp.converged);
  EXPECT_LE(topp.duration_s, uniform * (1.0 + 2.0 / r.grid_points));
}

TEST(TimeOptimal, HermitePathWithGivenVelocities) {
  const Model arm = light_arm();
  TimeOptimalRequest r =
      request_of({{0.0, vec({0.0, 0.2})}, {1.0, vec({0.5, 0.5})}}, vec({2.0, 2.0}), 200);
  r.path.waypoints[0].qd = vec({0.0, 0.0});
  r.path.waypoints[1].qd = vec({0.0, 0.0});
  const TimeOptimalTrajectory t = solve(arm, r);
  EXPECT_TRUE(t.hermite);
  EXPECT_NE(t.warnings[0].find("Hermite"), std::string::npos);
  EXPECT_TRUE(t.converged);
  EXPECT_LE(t.verified_joint_acceleration_ratio, 1.0 + kVerificationTolerance);
}

TEST(TimeOptimal, CancelledStops) {
  const Model& puma = shipped_model("puma560");
  std::atomic<bool> cancel{true};
  Workspace ws(puma);
  EXPECT_THROW(time_optimal_trajectory(puma, ws, puma_request(100), &cancel), Cancelled);
}

// The states are evaluated on several threads; every output is bit for bit the one thread's.
TEST(TimeOptimal, ThreadsDoNotChangeTheResult) {
  const Model& puma = shipped_model("puma560");
  TimeOptimalRequest r = puma_request(700);
  r.threads = 1;
  const TimeOptimalTrajectory one = solve(puma, r);
  EXPECT_EQ(state_threads(1, 700 * kVerificationFactor + 1), 1);
  for (int threads : {2, 3, 8}) {
    r.threads = threads;
    // 5 601 states: 8 threads get 700 each, above kMinStatesPerThread.
    ASSERT_EQ(state_threads(threads, 700 * kVerificationFactor + 1), threads);
    const TimeOptimalTrajectory many = solve(puma, r);
    EXPECT_EQ(many.duration_s, one.duration_s) << threads;
    EXPECT_EQ(many.passes, one.passes) << threads;
    EXPECT_EQ(many.verified_max_ratio, one.verified_max_ratio) << threads;
    EXPECT_EQ(many.verified_joint_velocity_ratio, one.verified_joint_velocity_ratio) << threads;
    EXPECT_EQ(many.verified_joint_acceleration_ratio, one.verified_joint_acceleration_ratio)
        << threads;
    ASSERT_EQ(many.grid.size(), one.grid.size());
    for (std::size_t i = 0; i < one.grid.size(); ++i) {
      EXPECT_EQ(many.grid[i].sdot, one.grid[i].sdot) << threads << " at " << i;
      EXPECT_EQ(many.grid[i].sddot, one.grid[i].sddot) << threads << " at " << i;
      EXPECT_EQ(many.grid[i].t_s, one.grid[i].t_s) << threads << " at " << i;
    }
    EXPECT_TRUE(many.sample_qdd == one.sample_qdd) << threads;
    EXPECT_TRUE(many.grid_speed_per_sdot_mps.cwiseEqual(one.grid_speed_per_sdot_mps).all())
        << threads;
    // NaN where a point does not move: compared as bits.
    EXPECT_EQ(0,
              std::memcmp(many.grid_permitted_mps.data(), one.grid_permitted_mps.data(),
                          sizeof(double) * static_cast<std::size_t>(one.grid_permitted_mps.size())))
        << threads;
    ASSERT_EQ(many.limiting.size(), one.limiting.size()) << threads;
    for (std::size_t k = 0; k < one.limiting.size(); ++k) {
      EXPECT_EQ(many.limiting[k].first_interval, one.limiting[k].first_interval);
      EXPECT_EQ(many.limiting[k].point, one.limiting[k].point);
      EXPECT_EQ(many.limiting[k].region, one.limiting[k].region);
      EXPECT_EQ(many.limiting[k].joint, one.limiting[k].joint);
    }
    EXPECT_EQ(many.warnings, one.warnings) << threads;
  }
  // 0: every core, and never more threads than kMinStatesPerThread states each.
  EXPECT_EQ(state_threads(0, 100), 1);
  EXPECT_EQ(state_threads(4, 3 * kMinStatesPerThread), 3);
  EXPECT_EQ(state_threads(0, 1'000'000),
            static_cast<int>(std::max(1u, std::thread::hardware_concurrency())));
}

// Every thread meets an error in its own run of states; the one reported is the first in order,
// as on one thread.
TEST(TimeOptimal, ThreadsReportTheFirstErrorInOrder) {
  const Model arm = light_arm();
  TimeOptimalRequest r =
      request_of({{0.0, vec({0.0, 0.2})}, {1.0, vec({0.5, 0.5})}}, vec({2.0, 2.0}), 2000);
  r.path.iso.regions = {"skull_forehead"};
  const std::string expected =
      "point 'tip' moves at s = 0 s towards region 'skull_forehead', which permits no contact "
      "of this type: no timing of the path is safe";
  for (int threads : {1, 4, 7}) {
    r.threads = threads;
    EXPECT_EQ(error_of([&] { solve(arm, r); }), expected) << threads;
  }
  // The spline overshoots joint 1's limit over a stretch of s: its lowest s is reported.
  r = request_of({{0.0, vec({0.0, 0.0})},
                  {0.1, vec({2.99, 0.0})},
                  {1.0, vec({2.99, 0.0})},
                  {1.1, vec({0.0, 0.0})}},
                 vec({2.0, 2.0}), 2000);
  r.threads = 1;
  const std::string overshoot = error_of([&] { solve(arm, r); });
  ASSERT_EQ(overshoot.rfind(
                "the spline through the waypoints leaves the limits of joint 'j1' at s = ", 0),
            0u)
      << overshoot;
  for (int threads : {2, 5}) {
    r.threads = threads;
    EXPECT_EQ(error_of([&] { solve(arm, r); }), overshoot) << threads;
  }
}

TEST(TimeOptimal, BadInputIsNamed) {
  const Model arm = light_arm();
  auto good = [] {
    return request_of({{0.0, vec({0.0, 0.2})}, {1.0, vec({0.5, 0.5})}}, vec({2.0, 2.0}), 100);
  };
  TimeOptimalRequest r = good();
  r.acceleration_limits = vec({1.0});
  EXPECT_EQ(error_of([&] { solve(arm, r); }),
            "acceleration_limits has 1 values but the robot has 2 joints");
  r = good();
  r.acceleration_limits[1] = 0.0;
  EXPECT_EQ(error_of([&] { solve(arm, r); }),
            "acceleration_limits[1] ('j2') = 0 must be positive and finite");
  r = good();
  r.acceleration_limits[0] = std::numeric_limits<double>::infinity();
  EXPECT_EQ(error_of([&] { solve(arm, r); }),
            "acceleration_limits[0] ('j1') = inf must be positive and finite");
  r = good();
  r.grid_points = 1;
  EXPECT_EQ(error_of([&] { solve(arm, r); }), "grid_points = 1 must be between 2 and 200000");
  r = good();
  r.output_period_s = 0.0;
  EXPECT_EQ(error_of([&] { solve(arm, r); }),
            "output_period_s = 0 must be finite and at least 1e-06 s");
  r = good();
  r.threads = -1;
  EXPECT_EQ(error_of([&] { solve(arm, r); }),
            "threads = -1 must be between 0 (every core) and 256");
  r = good();
  r.max_output_samples = 10;
  const std::string samples = error_of([&] { solve(arm, r); });
  EXPECT_NE(samples.find("samples; at most 10 are returned (raise output_period_s)"),
            std::string::npos)
      << samples;
  r = good();
  r.path.waypoints[1].t_s = 0.0;
  EXPECT_EQ(error_of([&] { solve(arm, r); }),
            "waypoints[1].t_s = 0 is not after waypoints[0].t_s = 0");
  // The spline overshoots: through 2.9, 2.99, 2.9 it passes above the limit 3 nowhere, but
  // 0, 2.99, 0 at uneven times with a 4th point does.
  r = request_of({{0.0, vec({0.0, 0.0})},
                  {0.1, vec({2.99, 0.0})},
                  {1.0, vec({2.99, 0.0})},
                  {1.1, vec({0.0, 0.0})}},
                 vec({2.0, 2.0}), 100);
  const std::string overshoot = error_of([&] { solve(arm, r); });
  EXPECT_EQ(overshoot.rfind(
                "the spline through the waypoints leaves the limits of joint 'j1' at s = ", 0),
            0u)
      << overshoot;
  // A moving point towards a region that permits no transient contact.
  r = good();
  r.path.iso.regions = {"skull_forehead"};
  EXPECT_EQ(error_of([&] { solve(arm, r); }),
            "point 'tip' moves at s = 0 s towards region 'skull_forehead', which permits no "
            "contact of this type: no timing of the path is safe");
}

}  // namespace
}  // namespace safetymap::engine
