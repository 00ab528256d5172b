// Checking and retiming joint trajectories: speeds against finite differences of forward
// kinematics, a closed-form planar arm, the uniform scaling factor against brute force, the
// retimed trajectory checked again from scratch, no motion, pressure contacts, the leading point
// of a box payload and every bad-input message.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <iostream>
#include <limits>
#include <sstream>

#include "core/common/error.hpp"
#include "core/kinematics/kinematics.hpp"
#include "core/model/urdf_loader.hpp"
#include "engine/trajectory.hpp"
#include "tests/support/error_of.hpp"
#include "tests/support/shipped_robots.hpp"

namespace safetymap::engine {
namespace {

using safetymap::testing::error_of;
using safetymap::testing::paper_payload;
using safetymap::testing::shipped_model;

// Two revolute joints about z, point masses m1 at the end of link 1 and m2 at the tip.
constexpr double kM1 = 3.0, kM2 = 1.5, kL1 = 0.4, kL2 = 0.3;

Model planar_arm() {
  std::ostringstream x;
  x << "<robot name='planar'><link name='base'/>"
    << "<joint name='j1' type='revolute'><parent link='base'/><child link='l1'/><axis xyz='0 0 "
       "1'/><limit lower='-3' upper='3' effort='1' velocity='10'/></joint>"
    << "<link name='l1'><inertial><origin xyz='" << kL1 << " 0 0'/><mass value='" << kM1
    << "'/><inertia ixx='0' ixy='0' ixz='0' iyy='0' iyz='0' izz='0'/></inertial></link>"
    << "<joint name='j2' type='revolute'><parent link='l1'/><child link='l2'/><origin xyz='" << kL1
    << " 0 0'/><axis xyz='0 0 1'/><limit lower='-3' upper='3' effort='1' "
    << "velocity='10'/></joint><link name='l2'><inertial><origin xyz='" << kL2
    << " 0 0'/><mass value='" << kM2
    << "'/><inertia ixx='0' ixy='0' ixz='0' iyy='0' iyz='0' izz='0'/></inertial></link>"
    << "<joint name='jt' type='fixed'><parent link='l2'/><child link='tip'/><origin xyz='" << kL2
    << " 0 0'/></joint><link name='tip'/></robot>";
  return load_urdf_string(x.str());
}

VecX vec(std::initializer_list<double> values) {
  VecX v(static_cast<Eigen::Index>(values.size()));
  Eigen::Index i = 0;
  for (double x : values) v[i++] = x;
  return v;
}

TrajectoryRequest request_of(std::vector<std::pair<double, VecX>> waypoints,
                             std::vector<std::string> regions = {"chest", "abdomen"}) {
  TrajectoryRequest r;
  for (auto& [t, q] : waypoints) r.waypoints.push_back({t, std::move(q), std::nullopt});
  r.iso.regions = std::move(regions);
  r.iso.contact = ContactType::kTransient;
  return r;
}

// A puma560 trajectory fast enough to exceed the chest's permitted speed in some segments only.
TrajectoryRequest puma_trajectory() {
  TrajectoryRequest r = request_of({{0.0, vec({0.0, 0.3, -0.5, 0.0, 0.4, 0.0})},
                                    {1.0, vec({0.1, 0.35, -0.55, 0.1, 0.4, 0.1})},
                                    {1.6, vec({0.9, 0.6, -0.9, 0.5, 0.2, 0.4})},
                                    {2.0, vec({1.5, 0.8, -1.2, 0.9, -0.1, 0.8})},
                                    {4.0, vec({1.6, 0.8, -1.25, 0.9, -0.1, 0.8})}});
  r.payload = paper_payload("ignored");
  r.points.push_back({PointOfInterest{"tool", Vec3(0.0, 0.0, 0.15)}, {}});
  r.resolution = 4;
  return r;
}

TrajectoryCheck check(const Model& model, const TrajectoryRequest& r) {
  Workspace ws(model);
  return check_trajectory(model, ws, r);
}

// Time stamps t0 + (t - t0) / s: every joint velocity times s.
TrajectoryRequest scaled(TrajectoryRequest r, double s) {
  const double t0 = r.waypoints.front().t_s;
  for (TrajectoryWaypoint& w : r.waypoints) w.t_s = t0 + (w.t_s - t0) / s;
  return r;
}

double max_joint_ratio(const TrajectoryCheck& c) {
  double r = 0.0;
  for (const TrajectorySample& s : c.samples) r = std::max(r, s.joint_velocity_ratio);
  return r;
}

// Position of a point on the tip body at q.
Vec3 point_position(const Model& model, const VecX& q, const Vec3& p_EP) {
  Workspace ws(model);
  forward_kinematics(model, ws, q);
  return ws.X_WE.apply(p_EP);
}

TEST(Trajectory, SpeedsMatchFiniteDifferencesOfForwardKinematics) {
  const Model& puma = shipped_model("puma560");
  const TrajectoryRequest r = puma_trajectory();
  const TrajectoryCheck c = check(puma, r);
  ASSERT_EQ(c.point_names, (std::vector<std::string>{"tip", "tool"}));
  ASSERT_EQ(c.samples.size(), 4u * 6u);
  // Central differences in time along the interpolated path, h = 1e-6 s: truncation error
  // O(h^2 |p'''|) and rounding O(1e-16 / h), both far below the 1e-7 m/s tolerance.
  const double h = 1e-6;
  for (const TrajectorySample& s : c.samples) {
    const TrajectoryWaypoint& a = r.waypoints[static_cast<std::size_t>(s.segment)];
    const TrajectoryWaypoint& b = r.waypoints[static_cast<std::size_t>(s.segment) + 1];
    const VecX qd = (b.q - a.q) / (b.t_s - a.t_s);
    EXPECT_LT((s.qd - qd).norm(), 1e-12);
    for (std::size_t p = 0; p < 2; ++p) {
      const Vec3 p_EP = p == 0 ? Vec3::Zero() : r.points[0].point.p_EP;
      const Vec3 v =
          (point_position(puma, s.q + h * qd, p_EP) - point_position(puma, s.q - h * qd, p_EP)) /
          (2 * h);
      const PointSpeed& ps = s.points[p];
      EXPECT_NEAR(ps.speed_mps, v.norm(), 1e-7) << "sample " << s.segment << "/" << s.step;
      ASSERT_TRUE(ps.u.has_value());
      EXPECT_LT((*ps.u - v.normalized()).norm(), 1e-6);
      ASSERT_TRUE(ps.permitted_mps.has_value());
      EXPECT_DOUBLE_EQ(ps.ratio, ps.speed_mps / *ps.permitted_mps);
    }
  }
}

TEST(Trajectory, PlanarArmMatchesTheClosedForm) {
  const Model arm = planar_arm();
  TrajectoryRequest r = request_of({{0.0, vec({0.2, 1.0})}, {0.5, vec({0.6, 0.7})}}, {"chest"});
  r.resolution = 3;
  const TrajectoryCheck c = check(arm, r);
  const Eigen::Vector2d qd(0.8, -0.6);  // (q1 - q0) / 0.5
  for (const TrajectorySample& s : c.samples) {
    const double q1 = s.q[0], q12 = s.q[0] + s.q[1], c2 = std::cos(s.q[1]);
    Eigen::Matrix2d J;
    J << -kL1 * std::sin(q1) - kL2 * std::sin(q12), -kL2 * std::sin(q12),
        kL1 * std::cos(q1) + kL2 * std::cos(q12), kL2 * std::cos(q12);
    Eigen::Matrix2d M;
    M << kM1 * kL1 * kL1 + kM2 * (kL1 * kL1 + kL2 * kL2 + 2 * kL1 * kL2 * c2),
        kM2 * (kL2 * kL2 + kL1 * kL2 * c2), kM2 * (kL2 * kL2 + kL1 * kL2 * c2), kM2 * kL2 * kL2;
    const Eigen::Vector2d v = J * qd;
    const Eigen::Vector2d u = v.normalized();
    const double mass = 1.0 / (u.dot(J * M.inverse() * J.transpose() * u));
    const PointSpeed& tip = s.points[0];
    EXPECT_NEAR(tip.speed_mps, v.norm(), 1e-12);
    ASSERT_TRUE(tip.mass.has_value());
    EXPECT_NEAR(tip.mass->mass_kg, mass, 1e-9 * mass);
    const double permitted = safe_velocity(mass, "chest", ContactType::kTransient).v_max_m_per_s;
    EXPECT_NEAR(*tip.permitted_mps, permitted, 1e-9 * permitted);
    EXPECT_NEAR(tip.ratio, v.norm() / permitted, 1e-9);
  }
}

TEST(Trajectory, UniformScalingFactorIsTight) {
  const Model& puma = shipped_model("puma560");
  const TrajectoryRequest r = puma_trajectory();
  const TrajectoryCheck c = check(puma, r);
  ASSERT_GT(c.max_ratio, 1.0);
  ASSERT_TRUE(c.limiting.has_value());
  EXPECT_EQ(c.iso_scaling, 1.0 / c.max_ratio);
  const TrajectorySample& at = c.samples[static_cast<std::size_t>(c.limiting->sample)];
  EXPECT_EQ(at.points[static_cast<std::size_t>(c.limiting->point)].ratio, c.max_ratio);
  EXPECT_EQ(c.regions[static_cast<std::size_t>(c.limiting->point)]
                     [static_cast<std::size_t>(c.limiting->region)],
            "chest");
  // Brute force: at s every checked speed is within its limit (to rounding, 1e-12); at
  // s (1 + 1e-9) some speed exceeds its limit.
  EXPECT_LE(check(puma, scaled(r, c.iso_scaling)).max_ratio, 1.0 + 1e-12);
  EXPECT_GT(check(puma, scaled(r, c.iso_scaling * (1.0 + 1e-9))).max_ratio, 1.0);
  // Uniform time scaling leaves directions and masses unchanged: the binding sample's ratio
  // scales exactly.
  const TrajectoryCheck half = check(puma, scaled(r, 0.5));
  EXPECT_NEAR(half.max_ratio, 0.5 * c.max_ratio, 1e-12 * c.max_ratio);
}

TEST(Trajectory, JointVelocityLimitIsReportedSeparately) {
  const Model& puma = shipped_model("puma560");
  TrajectoryRequest r = puma_trajectory();
  // Joint 1 moves 0.8 rad in 0.1 s: 8 rad/s against its 1.917 rad/s limit in segment 1 only.
  r.waypoints[2].t_s = 1.1;
  const TrajectoryCheck c = check(puma, r);
  EXPECT_EQ(c.segments_over_joint_limits, (std::vector<int>{1}));
  EXPECT_EQ(c.joint_limiting.joint, 0);
  EXPECT_EQ(c.samples[static_cast<std::size_t>(c.joint_limiting.sample)].segment, 1);
  EXPECT_NEAR(c.joint_velocity_ratio, 8.0 / 1.917, 1e-12);
  EXPECT_NEAR(c.joint_scaling, 1.917 / 8.0, 1e-12);
  Workspace ws(puma);
  const auto retimed = retime_trajectory(puma, ws, r, c);
  ASSERT_TRUE(retimed.has_value());
  EXPECT_TRUE(retimed->converged);
  EXPECT_LE(max_joint_ratio(check(puma,
                                  [&] {
                                    TrajectoryRequest again = r;
                                    again.waypoints = retimed->waypoints;
                                    return again;
                                  }())),
            1.0 + 1e-12);
}

TEST(Trajectory, RetimedTrajectoryIsWithinEveryLimitWhenCheckedAgain) {
  const Model& puma = shipped_model("puma560");
  const TrajectoryRequest r = puma_trajectory();
  const TrajectoryCheck c = check(puma, r);
  Workspace ws(puma);
  const std::optional<RetimedTrajectory> retimed = retime_trajectory(puma, ws, r, c);
  ASSERT_TRUE(retimed.has_value());
  EXPECT_TRUE(retimed->converged);
  ASSERT_EQ(retimed->waypoints.size(), r.waypoints.size());
  TrajectoryRequest again = r;
  again.waypoints = retimed->waypoints;
  const TrajectoryCheck after = check(puma, again);
  EXPECT_LE(after.max_ratio, 1.0);
  EXPECT_EQ(after.max_ratio, retimed->max_ratio);
  EXPECT_LE(max_joint_ratio(after), 1.0 + 1e-12);
  double added = 0.0;
  for (std::size_t k = 0; k < r.waypoints.size(); ++k) {
    EXPECT_EQ(retimed->waypoints[k].q, r.waypoints[k].q) << "the path is unchanged";
    if (k == 0) {
      EXPECT_EQ(retimed->waypoints[0].t_s, r.waypoints[0].t_s);
      continue;
    }
    const double before = r.waypoints[k].t_s - r.waypoints[k - 1].t_s;
    const double now = retimed->waypoints[k].t_s - retimed->waypoints[k - 1].t_s;
    EXPECT_GT(now, 0.0);
    EXPECT_NEAR(now, before * retimed->segment_factors[k - 1], 1e-12);
    added += now - before;
  }
  EXPECT_NEAR(retimed->added_time_s, added, 1e-12);
  EXPECT_GT(retimed->added_time_s, 0.0);
  // Slowing only where needed: a segment within every limit keeps its duration, a segment
  // over a limit is stretched by its ratio.
  std::vector<double> ratio(r.waypoints.size() - 1, 0.0);
  for (const TrajectorySample& s : c.samples) {
    for (const PointSpeed& p : s.points) {
      ratio[static_cast<std::size_t>(s.segment)] =
          std::max(ratio[static_cast<std::size_t>(s.segment)], p.ratio);
    }
  }
  bool some_kept = false, some_stretched = false;
  for (std::size_t k = 0; k < ratio.size(); ++k) {
    if (ratio[k] <= 1.0) {
      EXPECT_EQ(retimed->segment_factors[k], 1.0);
      some_kept = true;
    } else {
      EXPECT_NEAR(retimed->segment_factors[k], ratio[k], 1e-9 * ratio[k]);
      some_stretched = true;
    }
  }
  EXPECT_TRUE(some_kept);
  EXPECT_TRUE(some_stretched);
}

// Brute force: every point and joint at (resolution + 1) * factor + 1 samples per segment,
// through the one-state speed limit, q interpolated linearly and qd as the check models it.
TrajectoryVerification recheck_by_brute_force(const Model& model, const TrajectoryRequest& r,
                                              int factor) {
  const SpeedLimitPlan plan = plan_speed_limit(model, r);
  Workspace ws(model);
  StateSpeedLimit state;
  TrajectoryVerification out;
  const int steps = (r.resolution + 1) * factor;
  for (std::size_t k = 0; k + 1 < r.waypoints.size(); ++k) {
    const TrajectoryWaypoint& a = r.waypoints[k];
    const TrajectoryWaypoint& b = r.waypoints[k + 1];
    for (int j = 0; j <= steps; ++j) {
      const double s = static_cast<double>(j) / steps;
      const VecX q = (1.0 - s) * a.q + s * b.q;
      const VecX qd =
          a.qd ? VecX((1.0 - s) * *a.qd + s * *b.qd) : VecX((b.q - a.q) / (b.t_s - a.t_s));
      speed_limit_at(model, ws, r, plan, q, qd, state);
      out.max_ratio = std::max(out.max_ratio, state.max_ratio);
      out.joint_velocity_ratio =
          std::max(out.joint_velocity_ratio, state.sample.joint_velocity_ratio);
      ++out.samples;
    }
  }
  return out;
}

void expect_verified_by_brute_force(const Model& model, const TrajectoryRequest& r,
                                    const TrajectoryCheck& c) {
  const TrajectoryVerification brute = recheck_by_brute_force(model, r, 8);
  EXPECT_EQ(c.verified_samples, brute.samples);
  EXPECT_EQ(c.verified_samples, (r.waypoints.size() - 1) * (8 * (r.resolution + 1) + 1));
  EXPECT_NEAR(c.verified_max_ratio, brute.max_ratio, 1e-12 * brute.max_ratio);
  EXPECT_NEAR(c.verified_joint_velocity_ratio, brute.joint_velocity_ratio,
              1e-12 * brute.joint_velocity_ratio);
  // The checked samples are among the re-check's, bit for bit.
  EXPECT_GE(c.verified_max_ratio, c.max_ratio);
  EXPECT_GE(c.verified_joint_velocity_ratio, c.joint_velocity_ratio);
}

TEST(Trajectory, VerifiedRatiosEqualABruteForceRecheckAtEightTimesTheSamples) {
  const Model& puma = shipped_model("puma560");
  TrajectoryRequest r = puma_trajectory();
  const TrajectoryCheck c = check(puma, r);
  expect_verified_by_brute_force(puma, r, c);
  EXPECT_GT(c.verified_max_ratio, 0.0);
  // Given joint velocities, interpolated linearly between the waypoints.
  const std::vector<VecX> qd = {vec({0, 0, 0, 0, 0, 0}), vec({1.2, 0.4, -0.5, 0.6, -0.3, 0.5}),
                                vec({1.5, 0.5, -0.7, 0.9, -0.5, 0.9}),
                                vec({0.4, 0.1, -0.1, 0.2, 0.0, 0.2}), vec({0, 0, 0, 0, 0, 0})};
  for (std::size_t k = 0; k < qd.size(); ++k) r.waypoints[k].qd = qd[k];
  r.resolution = 1;
  expect_verified_by_brute_force(puma, r, check(puma, r));
  Workspace ws(puma);
  const TrajectoryVerification alone = verify_trajectory(puma, ws, r);
  EXPECT_EQ(alone.max_ratio, check(puma, r).verified_max_ratio);
}

// The planar arm's shoulder and elbow together, the elbow passing through straight: the tip is
// fastest in the middle of the segment, where resolution 0 checks nothing.
TrajectoryRequest planar_through_straight(double duration_s) {
  TrajectoryRequest r =
      request_of({{0.0, vec({0.0, -1.2})}, {duration_s, vec({1.0, 1.2})}}, {"chest"});
  r.resolution = 0;
  return r;
}

TEST(Trajectory, PeakBetweenCheckedSamplesIsFoundByTheRecheck) {
  const Model arm = planar_arm();
  const TrajectoryRequest r = planar_through_straight(1.0);
  const TrajectoryCheck c = check(arm, r);
  expect_verified_by_brute_force(arm, r, c);
  EXPECT_GT(c.verified_max_ratio, 1.01 * c.max_ratio);
  EXPECT_GT(c.verified_joint_velocity_ratio, 0.0);
  // Constant qd: the joint velocity ratio is the same at every sample.
  EXPECT_EQ(c.verified_joint_velocity_ratio, c.joint_velocity_ratio);
  EXPECT_THAT(c.notes, ::testing::Contains(::testing::HasSubstr("9 samples per segment")));
}

TEST(Trajectory, RetimedTrajectoryIsRecheckedBetweenItsSamples) {
  const Model arm = planar_arm();
  // Fast: stretched by its ratio at the segment's ends, it still exceeds the limit in between.
  const TrajectoryRequest fast = planar_through_straight(0.2);
  const TrajectoryCheck c = check(arm, fast);
  ASSERT_GT(c.max_ratio, 1.0);
  Workspace ws(arm);
  const auto retimed = retime_trajectory(arm, ws, fast, c);
  ASSERT_TRUE(retimed.has_value());
  EXPECT_TRUE(retimed->converged) << "within every limit at the checked samples";
  TrajectoryRequest again = fast;
  again.waypoints = retimed->waypoints;
  const TrajectoryVerification brute = recheck_by_brute_force(arm, again, 8);
  EXPECT_NEAR(retimed->verified_max_ratio, brute.max_ratio, 1e-12 * brute.max_ratio);
  EXPECT_NEAR(retimed->verified_joint_velocity_ratio, brute.joint_velocity_ratio,
              1e-12 * brute.joint_velocity_ratio);
  EXPECT_GT(retimed->verified_max_ratio, 1.0 + 1e-9);
  EXPECT_FALSE(retimed->holds_between_samples);
  EXPECT_THAT(retimed->warning,
              ::testing::HasSubstr("exceeds a limit between its checked samples"));
  EXPECT_THAT(retimed->warning, ::testing::HasSubstr(format_number(retimed->verified_max_ratio)));
  EXPECT_THAT(
      retimed->warning,
      ::testing::HasSubstr(format_number(100.0 * (retimed->verified_max_ratio - 1.0)) + " % over"));
  // Slow: it holds between its samples too, and says nothing.
  const TrajectoryRequest slow = planar_through_straight(20.0);
  const TrajectoryCheck slow_check = check(arm, slow);
  const auto unchanged = retime_trajectory(arm, ws, slow, slow_check);
  ASSERT_TRUE(unchanged.has_value());
  EXPECT_LE(unchanged->verified_max_ratio, 1.0);
  EXPECT_EQ(unchanged->verified_max_ratio, slow_check.verified_max_ratio);
  EXPECT_TRUE(unchanged->holds_between_samples);
  EXPECT_EQ(unchanged->warning, "");
}

TEST(Trajectory, RecheckStopsOnCancel) {
  const Model& puma = shipped_model("puma560");
  const TrajectoryRequest r = puma_trajectory();
  Workspace ws(puma);
  std::atomic<bool> cancel{true};
  EXPECT_THROW(verify_trajectory(puma, ws, r, &cancel), Cancelled);
}

TEST(Trajectory, RetimingSurvivesRoundingOfLateTimeStamps) {
  // Short segments late in time: a new time stamp's rounding (ulp(1000 s) = 1.1e-13 s) is 1e-10
  // of a segment's 1 ms, far above a ratio's rounding.
  const Model& puma = shipped_model("puma560");
  TrajectoryRequest r;
  r.iso.regions = {"chest"};
  for (int k = 0; k < 500; ++k) {
    const double s = k / 500.0;
    r.waypoints.push_back({1000.0 + 1e-3 * k,
                           vec({std::sin(3 * s), 0.3 + 0.4 * s, -0.5, std::cos(2 * s), 0.4, s}),
                           std::nullopt});
  }
  const TrajectoryCheck c = check(puma, r);
  ASSERT_GT(c.max_ratio, 1.0);
  Workspace ws(puma);
  const auto retimed = retime_trajectory(puma, ws, r, c);
  ASSERT_TRUE(retimed.has_value());
  EXPECT_TRUE(retimed->converged);
  EXPECT_EQ(retimed->passes, 1);
  TrajectoryRequest again = r;
  again.waypoints = retimed->waypoints;
  EXPECT_LE(check(puma, again).max_ratio, 1.0);
}

TEST(Trajectory, SlowTrajectoryIsUnchanged) {
  const Model& puma = shipped_model("puma560");
  const TrajectoryRequest r = scaled(puma_trajectory(), 0.1);
  const TrajectoryCheck c = check(puma, r);
  ASSERT_LT(c.max_ratio, 1.0);
  EXPECT_EQ(c.iso_scaling, 1.0);
  Workspace ws(puma);
  const auto retimed = retime_trajectory(puma, ws, r, c);
  ASSERT_TRUE(retimed.has_value());
  EXPECT_EQ(retimed->added_time_s, 0.0);
  EXPECT_EQ(retimed->passes, 1);
  for (std::size_t k = 0; k < r.waypoints.size(); ++k) {
    EXPECT_EQ(retimed->waypoints[k].t_s, r.waypoints[k].t_s);
  }
}

TEST(Trajectory, GivenJointVelocitiesAreInterpolatedAndRetimed) {
  const Model& puma = shipped_model("puma560");
  TrajectoryRequest r = puma_trajectory();
  const std::vector<VecX> qd = {vec({0, 0, 0, 0, 0, 0}), vec({1.2, 0.4, -0.5, 0.6, -0.3, 0.5}),
                                vec({1.5, 0.5, -0.7, 0.9, -0.5, 0.9}),
                                vec({0.4, 0.1, -0.1, 0.2, 0.0, 0.2}), vec({0, 0, 0, 0, 0, 0})};
  for (std::size_t k = 0; k < qd.size(); ++k) r.waypoints[k].qd = qd[k];
  const TrajectoryCheck c = check(puma, r);
  // Two fifths into segment 1 (step 2 of 5) the joint velocity is 0.6 qd[1] + 0.4 qd[2].
  const TrajectorySample& mid = c.samples[6 + 2];
  ASSERT_EQ(mid.segment, 1);
  EXPECT_LT((mid.qd - (0.6 * qd[1] + 0.4 * qd[2])).norm(), 1e-15);
  ASSERT_GT(c.max_ratio, 1.0);
  Workspace ws(puma);
  const auto retimed = retime_trajectory(puma, ws, r, c);
  ASSERT_TRUE(retimed.has_value());
  EXPECT_TRUE(retimed->converged);
  TrajectoryRequest again = r;
  again.waypoints = retimed->waypoints;
  EXPECT_LE(check(puma, again).max_ratio, 1.0);
  // Waypoint 0 stands still (zero qd): nothing to scale, and it stays at rest.
  EXPECT_EQ(*retimed->waypoints[0].qd, qd[0]);
}

TEST(Trajectory, StandingStillIsNoMotion) {
  const Model& puma = shipped_model("puma560");
  const VecX q = vec({0.0, 0.3, -0.5, 0.0, 0.4, 0.0});
  TrajectoryRequest r =
      request_of({{0.0, q}, {1.0, q}, {1.5, vec({0.2, 0.3, -0.5, 0.0, 0.4, 0.0})}});
  r.resolution = 1;
  const TrajectoryCheck c = check(puma, r);
  for (const TrajectorySample& s : c.samples) {
    const PointSpeed& tip = s.points[0];
    if (s.segment == 0) {
      EXPECT_EQ(tip.speed_mps, 0.0);
      EXPECT_FALSE(tip.u.has_value());
      EXPECT_FALSE(tip.mass.has_value());
      EXPECT_FALSE(tip.permitted_mps.has_value());
      EXPECT_EQ(tip.region, -1);
      EXPECT_EQ(tip.ratio, 0.0);
    } else {
      EXPECT_TRUE(tip.u.has_value());
      EXPECT_GT(tip.ratio, 0.0);
    }
  }
  ASSERT_TRUE(c.limiting.has_value());
  EXPECT_EQ(c.samples[static_cast<std::size_t>(c.limiting->sample)].segment, 1);

  const TrajectoryCheck still = check(puma, request_of({{0.0, q}, {1.0, q}}));
  EXPECT_FALSE(still.limiting.has_value());
  EXPECT_EQ(still.max_ratio, 0.0);
  EXPECT_EQ(still.iso_scaling, 1.0);
}

TEST(Trajectory, PalmContactPressureBinds) {
  const Model& puma = shipped_model("puma560");
  TrajectoryRequest r = puma_trajectory();
  r.payload.reset();
  r.points[0].point.contact = PressureContact{"palm_dominant", 0.25};
  const TrajectoryCheck c = check(puma, r);
  ASSERT_EQ(c.regions[1], (std::vector<std::string>{"chest", "abdomen", "hand_fingers"}));
  for (const TrajectorySample& s : c.samples) {
    const PointSpeed& tool = s.points[1];
    ASSERT_TRUE(tool.mass.has_value());
    // Transient: 2 x 260 N/cm^2 x 0.25 cm^2 = 130 N, below the hand's 2 x 140 N.
    const SafeVelocity palm =
        safe_velocity(tool.mass->mass_kg, "hand_fingers", ContactType::kTransient,
                      PressureContact{"palm_dominant", 0.25});
    EXPECT_EQ(palm.binding, BindingLimit::kPressure);
    EXPECT_EQ(tool.region, 2);
    EXPECT_EQ(tool.binding, BindingLimit::kPressure);
    EXPECT_EQ(*tool.permitted_mps, palm.v_max_m_per_s);
    EXPECT_LT(*tool.permitted_mps,
              safe_velocity(tool.mass->mass_kg, "chest", ContactType::kTransient).v_max_m_per_s);
  }
}

TEST(Trajectory, PointRegionsReplaceTheDefault) {
  const Model& puma = shipped_model("puma560");
  TrajectoryRequest r = puma_trajectory();
  r.points[0].regions = {"hand_fingers"};
  const TrajectoryCheck c = check(puma, r);
  EXPECT_EQ(c.regions[0], (std::vector<std::string>{"chest", "abdomen"}));
  EXPECT_EQ(c.regions[1], (std::vector<std::string>{"hand_fingers"}));
  for (const TrajectorySample& s : c.samples) {
    const PointSpeed& tool = s.points[1];
    EXPECT_EQ(
        *tool.permitted_mps,
        safe_velocity(tool.mass->mass_kg, "hand_fingers", ContactType::kTransient).v_max_m_per_s);
  }
}

TEST(Trajectory, RegionWithoutPermittedContactCannotBeRetimed) {
  // ISO/TS 15066 permits no transient contact with the skull: any motion exceeds it.
  const Model& puma = shipped_model("puma560");
  TrajectoryRequest r = puma_trajectory();
  r.iso.regions = {"skull_forehead"};
  const TrajectoryCheck c = check(puma, r);
  EXPECT_EQ(c.max_ratio, std::numeric_limits<double>::infinity());
  EXPECT_EQ(c.iso_scaling, 0.0);
  Workspace ws(puma);
  EXPECT_FALSE(retime_trajectory(puma, ws, r, c).has_value());
  // Quasi-static contact is permitted: a finite factor and a retiming.
  r.iso.contact = ContactType::kQuasiStatic;
  const TrajectoryCheck quasi_static = check(puma, r);
  EXPECT_GT(quasi_static.iso_scaling, 0.0);
  EXPECT_TRUE(retime_trajectory(puma, ws, r, quasi_static).has_value());
}

TEST(Trajectory, BoxPayloadLeadingPointIsChecked) {
  const Model& puma = shipped_model("puma560");
  TrajectoryRequest r = puma_trajectory();
  BoxShape box;
  box.centre_m = Vec3(0.0, 0.0, 0.1);
  box.half_extents_m = Vec3(0.2, 0.05, 0.1);
  r.payload->shape = PayloadShape{box};
  const TrajectoryCheck c = check(puma, r);
  ASSERT_EQ(c.point_names.back(), "leading");
  const double h = 1e-6;
  for (const TrajectorySample& s : c.samples) {
    Workspace ws(puma);
    forward_kinematics(puma, ws, s.q);
    const Vec3 v_tip = (point_position(puma, s.q + h * s.qd, Vec3::Zero()) -
                        point_position(puma, s.q - h * s.qd, Vec3::Zero())) /
                       (2 * h);
    // The box corner farthest along the tip's motion, by the sign of u in box axes.
    const Vec3 u_E = ws.X_WE.R.transpose() * v_tip;
    Vec3 corner = box.centre_m;
    for (int i = 0; i < 3; ++i) corner[i] += std::copysign(box.half_extents_m[i], u_E[i]);
    const Vec3 v = (point_position(puma, s.q + h * s.qd, corner) -
                    point_position(puma, s.q - h * s.qd, corner)) /
                   (2 * h);
    const PointSpeed& leading = s.points.back();
    EXPECT_NEAR(leading.speed_mps, v.norm(), 1e-7);
    ASSERT_TRUE(leading.mass.has_value());
  }
}

// The masses come from the payload's factored update (SpeedLimitPlan::payload_update). They
// equal the unfactored law, reflected_mass(T K_pseudo* T^T) with K_pseudo* = exact_update(K_pseudo,
// C) at each point's offset, to rounding: measured 1.7e-12 relative at most (the leading point,
// 0.2 m from the tip), tolerance 1e-10 as the payload's own tests (tests/core/payload_test.cpp).
TEST(Trajectory, PayloadMassesEqualTheUnfactoredExactUpdate) {
  const Model& puma = shipped_model("puma560");
  TrajectoryRequest r = puma_trajectory();
  BoxShape box;
  box.centre_m = Vec3(0.0, 0.0, 0.1);
  box.half_extents_m = Vec3(0.2, 0.05, 0.1);
  r.payload->shape = PayloadShape{box};
  const TrajectoryCheck c = check(puma, r);
  ASSERT_EQ(c.point_names, (std::vector<std::string>{"tip", "tool", "leading"}));
  Workspace ws(puma);
  double worst = 0.0;
  int compared = 0;
  for (const TrajectorySample& s : c.samples) {
    compute_dynamics(puma, ws, s.q);
    const Mat6 K_pseudo_star =
        exact_update(ws.K_pseudo, payload_spatial_inertia(*r.payload, ws.X_WE.R));
    const Vec3 v_tip = ws.J_WE.topRows<3>() * s.qd;
    const Vec3 offsets[3] = {Vec3::Zero(), ws.X_WE.R * r.points[0].point.p_EP,
                             ws.X_WE.R * leading_point(*r.payload->shape, ws.X_WE.R, v_tip)};
    for (std::size_t p = 0; p < 3; ++p) {
      const PointSpeed& ps = s.points[p];
      ASSERT_TRUE(ps.mass.has_value() && ps.u.has_value());
      const ReflectedMass reference =
          reflected_mass(shift_pseudo_kinetic_energy(K_pseudo_star, offsets[p]), *ps.u);
      ASSERT_TRUE(reference.reachable && ps.mass->reachable);
      const double error = std::abs(ps.mass->mass_kg - reference.mass_kg) / reference.mass_kg;
      EXPECT_LE(error, 1e-10) << c.point_names[p] << " at t = " << s.t_s;
      worst = std::max(worst, error);
      ++compared;
    }
  }
  std::cout << compared << " masses, largest relative difference " << worst << "\n";
  EXPECT_GT(compared, 30);
}

TEST(Trajectory, LeadingPointFollowsThePayloadWhenTheTipTurnsInPlace) {
  // Only joint 6 moves: its axis passes through the tip origin, so the tip has no motion, and the
  // leading point is chosen along the payload centre of mass's velocity.
  const Model& puma = shipped_model("puma560");
  TrajectoryRequest r = request_of(
      {{0.0, vec({0.0, 0.3, -0.5, 0.0, 0.4, 0.0})}, {1.0, vec({0.0, 0.3, -0.5, 0.0, 0.4, 1.0})}});
  r.payload = paper_payload("ignored");
  BoxShape box;
  box.half_extents_m = Vec3(0.2, 0.05, 0.1);
  r.payload->shape = PayloadShape{box};
  const TrajectoryCheck c = check(puma, r);
  const double h = 1e-6;
  for (const TrajectorySample& s : c.samples) {
    EXPECT_FALSE(s.points[0].u.has_value()) << "the tip turns in place";
    Workspace ws(puma);
    forward_kinematics(puma, ws, s.q);
    const Vec3 v_com = (point_position(puma, s.q + h * s.qd, r.payload->p_ECm) -
                        point_position(puma, s.q - h * s.qd, r.payload->p_ECm)) /
                       (2 * h);
    const Vec3 u_E = ws.X_WE.R.transpose() * v_com;
    Vec3 corner = Vec3::Zero();
    for (int i = 0; i < 3; ++i) corner[i] = std::copysign(box.half_extents_m[i], u_E[i]);
    const Vec3 v = (point_position(puma, s.q + h * s.qd, corner) -
                    point_position(puma, s.q - h * s.qd, corner)) /
                   (2 * h);
    const PointSpeed& leading = s.points.back();
    ASSERT_TRUE(leading.u.has_value());
    EXPECT_NEAR(leading.speed_mps, v.norm(), 1e-7);
    EXPECT_GT(leading.ratio, 0.0);
  }
}

TEST(Trajectory, BadInputIsNamed) {
  const Model& puma = shipped_model("puma560");
  const auto message = [&](const TrajectoryRequest& r) {
    return error_of([&] { check(puma, r); });
  };
  const TrajectoryRequest good = puma_trajectory();
  TrajectoryRequest r = good;
  r.waypoints[3].t_s = r.waypoints[2].t_s;
  EXPECT_EQ(message(r), "waypoints[3].t_s = 1.6 is not after waypoints[2].t_s = 1.6");
  r = good;
  r.waypoints[1].t_s = std::nan("");
  EXPECT_EQ(message(r), "waypoints[1].t_s = nan is not finite");
  r = good;
  r.waypoints[2].q = vec({0, 0, 0});
  EXPECT_EQ(message(r), "waypoints[2].q has 3 values but the robot has 6 joints");
  r = good;
  r.waypoints[2].q[1] = std::numeric_limits<double>::infinity();
  EXPECT_EQ(message(r), "waypoints[2].q[1] (joint 'joint2') = inf is not finite");
  r = good;
  r.waypoints[4].q[0] = 3.0;
  EXPECT_EQ(message(r),
            "waypoints[4].q[0] = 3 is outside the limits [-2.792526803190927, 2.792526803190927] "
            "rad of joint 'joint1'");
  r = good;
  r.waypoints[0].qd = vec({0, 0, 0, 0, 0, 0});
  EXPECT_EQ(message(r),
            "waypoints[1].qd is missing but waypoints[0].qd is given; give qd at every waypoint "
            "or at none");
  r = good;
  r.waypoints[2].qd = vec({0, 0, 0, 0, 0, 0});
  EXPECT_EQ(message(r),
            "waypoints[2].qd is given but waypoints[0].qd is not; give qd at every waypoint or "
            "at none");
  r = good;
  for (TrajectoryWaypoint& w : r.waypoints) w.qd = vec({0, 0, 0, 0, 0, 0});
  r.waypoints[3].qd->resize(5);
  EXPECT_EQ(message(r), "waypoints[3].qd has 5 values but the robot has 6 joints");
  r = good;
  r.waypoints.resize(1);
  EXPECT_EQ(message(r), "waypoints has 1 waypoint; a trajectory needs at least 2");
  r = good;
  r.waypoints.assign(kMaxTrajectoryWaypoints + 1, good.waypoints[0]);
  EXPECT_EQ(message(r), "waypoints has 100001 waypoints; at most 100000 are accepted");
  r = good;
  r.resolution = -1;
  EXPECT_EQ(message(r), "resolution = -1 must be between 0 and 1000 samples between waypoints");
  r = good;
  r.waypoints.assign(1001, good.waypoints[0]);
  r.resolution = 1000;
  EXPECT_EQ(message(r),
            "1000 segments at resolution 1000 give 1002000 checked samples; at most 200000 are "
            "accepted (lower the resolution)");
  r = good;
  r.waypoints[1].t_s = 5e-324;
  r.waypoints[0].t_s = 0.0;
  EXPECT_EQ(
      message(r),
      "waypoints[1].t_s - waypoints[0].t_s = 5e-324 s is too short: the joint velocity is not "
      "finite");
  r = good;
  for (TrajectoryWaypoint& w : r.waypoints) w.qd = vec({0, 0, 0, 0, 0, 0});
  r.waypoints[2].qd = vec({1e308, 1e308, 0, 0, 0, 0});
  EXPECT_EQ(message(r),
            "the speed of point 'tip' between waypoints[1].qd and waypoints[2].qd is not finite");
  r = good;
  r.iso.regions.clear();
  EXPECT_EQ(message(r),
            "regions is empty: give the default body region (for the tip, the leading point and "
            "every point without its own regions)");
  r = good;
  r.points[0].regions = {"chest", "chest"};
  EXPECT_EQ(message(r), "points[0].regions[1] = 'chest' repeats regions[0]; give each region once");
  r = good;
  r.points[0].point.p_EP.x() = std::nan("");
  EXPECT_EQ(message(r), "points[0] ('tool') has a non-finite coordinate");
}

TEST(SpeedLimit, EveryStateEqualsTheTrajectorysSample) {
  // A controller's state (q, qd) gives bit for bit what the trajectory check gives at that
  // sample: the same points, masses, permitted speeds and ratios, with one plan reused.
  const Model& puma = shipped_model("puma560");
  TrajectoryRequest r = puma_trajectory();
  BoxShape box;
  box.half_extents_m = Vec3(0.1, 0.05, 0.1);
  r.payload->shape = PayloadShape{box};
  r.points[0].point.contact = PressureContact{"palm_dominant", 2.0};
  const TrajectoryCheck c = check(puma, r);
  const SpeedLimitPlan plan = plan_speed_limit(puma, r);
  EXPECT_EQ(plan.point_names, c.point_names);
  Workspace ws(puma);
  StateSpeedLimit state;
  double largest = 0.0;
  for (const TrajectorySample& s : c.samples) {
    speed_limit_at(puma, ws, r, plan, s.q, s.qd, state);
    ASSERT_EQ(state.sample.points.size(), s.points.size());
    double max_ratio = 0.0;
    for (std::size_t p = 0; p < s.points.size(); ++p) {
      const PointSpeed& a = state.sample.points[p];
      const PointSpeed& b = s.points[p];
      EXPECT_EQ(a.speed_mps, b.speed_mps);
      EXPECT_EQ(a.permitted_mps, b.permitted_mps);
      EXPECT_EQ(a.ratio, b.ratio);
      EXPECT_EQ(a.region, b.region);
      ASSERT_EQ(a.mass.has_value(), b.mass.has_value());
      if (a.mass) {
        EXPECT_EQ(a.mass->mass_kg, b.mass->mass_kg);
      }
      max_ratio = std::max(max_ratio, b.ratio);
    }
    EXPECT_EQ(state.max_ratio, max_ratio);
    EXPECT_EQ(state.scaling, max_ratio > 1.0 ? 1.0 / max_ratio : 1.0);
    EXPECT_EQ(state.sample.joint_velocity_ratio, s.joint_velocity_ratio);
    largest = std::max(largest, state.max_ratio);
  }
  EXPECT_EQ(largest, c.max_ratio);
  EXPECT_GT(largest, 1.0) << "the trajectory must exceed a limit somewhere";
}

TEST(SpeedLimit, StandingStillHasNoLimitingPoint) {
  const Model& puma = shipped_model("puma560");
  const TrajectoryRequest r = puma_trajectory();
  const SpeedLimitPlan plan = plan_speed_limit(puma, r);
  Workspace ws(puma);
  StateSpeedLimit state;
  speed_limit_at(puma, ws, r, plan, r.waypoints[0].q, VecX::Zero(6), state);
  EXPECT_FALSE(state.limiting.has_value());
  EXPECT_EQ(state.scaling, 1.0);
  EXPECT_EQ(state.max_ratio, 0.0);
  for (const PointSpeed& p : state.sample.points) EXPECT_FALSE(p.u.has_value());
}

TEST(SpeedLimit, BadStateIsNamed) {
  const Model& puma = shipped_model("puma560");
  const TrajectoryRequest r = puma_trajectory();
  const SpeedLimitPlan plan = plan_speed_limit(puma, r);
  Workspace ws(puma);
  StateSpeedLimit state;
  const auto message = [&](const VecX& q, const VecX& qd) {
    return error_of([&] {
      speed_limit_at(puma, ws, r, plan, q, qd, state, "joint_positions_rad",
                     "joint_velocities_radps");
    });
  };
  EXPECT_EQ(message(vec({0, 0, 0}), VecX::Zero(6)),
            "joint_positions_rad has 3 values but the robot has 6 joints");
  EXPECT_EQ(message(r.waypoints[0].q, vec({0, 0, std::nan(""), 0, 0, 0})),
            "joint_velocities_radps[2] (joint 'joint3') = nan is not finite");
  EXPECT_EQ(message(r.waypoints[0].q, vec({1e308, 1e308, 0, 0, 0, 0})),
            "the speed of point 'tip' at joint_velocities_radps is not finite");
  TrajectoryRequest no_regions = r;
  no_regions.iso.regions.clear();
  EXPECT_EQ(error_of([&] { plan_speed_limit(puma, no_regions); }),
            "regions is empty: give the default body region (for the tip, the leading point and "
            "every point without its own regions)");
}

}  // namespace
}  // namespace safetymap::engine
