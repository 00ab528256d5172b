// Redundancy-based mass reduction on the Panda: the pose is kept, the result is at least as good
// as a dense random self-motion sampling, it is deterministic; 6-joint arms get "no redundancy".
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <Eigen/QR>
#include <cstring>
#include <random>

#include "core/common/error.hpp"
#include "core/model/urdf_loader.hpp"
#include "core/refine/redundancy.hpp"
#include "tests/support/shipped_robots.hpp"

namespace safetymap {
namespace {

using ::testing::HasSubstr;

const Model& load(const std::string& name) {
  return testing::shipped_model(name);
}

const Model& panda() {
  return load("panda");
}

/// Deterministic configurations well inside the limits.
VecX configuration(const Model& model, unsigned seed) {
  std::mt19937 rng(seed);
  VecX q(model.dof());
  for (int i = 0; i < model.dof(); ++i) {
    const Dof& d = model.dof_at(i);
    q[i] = 0.5 * (d.lower + d.upper) +
           0.35 * (d.upper - d.lower) * std::uniform_real_distribution<double>(-1, 1)(rng);
  }
  return q;
}

double mass_at(const Model& model, const VecX& q, const Vec3& p_EP, const Vec3& u) {
  Workspace ws(model);
  compute_dynamics(model, ws, q);
  return reflected_mass(shift_pseudo_kinetic_energy(ws.K_pseudo, ws.X_WE.R * p_EP), u.normalized())
      .mass_kg;
}

/// Position and orientation error of q against the target pose, by AngleAxis (independent of
/// the library's rotation_error).
std::pair<double, double> pose_error(const Model& model, const VecX& q, const Pose& target) {
  Workspace ws(model);
  forward_kinematics(model, ws, q);
  return {(ws.X_WE.p - target.p).norm(),
          Eigen::AngleAxisd(target.R.transpose() * ws.X_WE.R).angle()};
}

/// The oracle: a dense random walk on the self-motion. Each step moves along a random null-space
/// direction of the tip Jacobian by up to 0.1 rad and is projected back with damped Newton
/// (written here, independently of project_to_pose); steps leaving the limits or failing to
/// converge are rejected. Returns the lowest mass visited.
double random_self_motion_minimum(const Model& model, const VecX& q0, const Vec3& p_EP,
                                  const Vec3& u, int steps, unsigned seed) {
  const int n = model.dof();
  Workspace ws(model);
  forward_kinematics(model, ws, q0);
  const Pose target = ws.X_WE;
  std::mt19937 rng(seed);
  VecX q = q0;
  double best = mass_at(model, q0, p_EP, u);
  for (int s = 0; s < steps; ++s) {
    forward_kinematics(model, ws, q);
    tip_jacobian(model, ws);
    const MatX N = Eigen::FullPivLU<MatX>(ws.J_WE).kernel();
    VecX z = VecX::Zero(n);
    for (int c = 0; c < N.cols(); ++c) z += std::normal_distribution<double>()(rng) * N.col(c);
    VecX x = q + std::uniform_real_distribution<double>(0.0, 0.1)(rng) * z.normalized();
    bool ok = false;
    for (int it = 0; it < 30 && !ok; ++it) {
      forward_kinematics(model, ws, x);
      tip_jacobian(model, ws);
      const Eigen::AngleAxisd aa(ws.X_WE.R * target.R.transpose());
      Vec6 e;
      e << ws.X_WE.p - target.p, aa.angle() * aa.axis();  // world-frame rotation error
      if (e.norm() < 1e-11) {
        ok = true;
        break;
      }
      const Mat6 A = ws.J_WE * ws.J_WE.transpose() + 1e-10 * Mat6::Identity();
      x -= ws.J_WE.transpose() * A.ldlt().solve(e);
    }
    bool inside = true;
    for (int i = 0; i < n; ++i)
      inside = inside && x[i] >= model.dof_at(i).lower && x[i] <= model.dof_at(i).upper;
    if (!ok || !inside) continue;
    q = x;
    best = std::min(best, mass_at(model, q, p_EP, u));
  }
  return best;
}

TEST(Redundancy, SixJointArmsHaveNoRedundancy) {
  for (const char* name : {"puma560", "ur5e"}) {
    MassReductionRequest r;
    r.q0 = VecX::Zero(6);
    try {
      minimize_reflected_mass(load(name), r);
      ADD_FAILURE() << name << ": no error";
    } catch (const NotApplicable& e) {
      EXPECT_THAT(e.what(), HasSubstr("no redundancy"));
      EXPECT_THAT(e.what(), HasSubstr("has 6 joints"));
    }
  }
}

TEST(Redundancy, KeepsThePoseAndLowersTheMass) {
  const Model& model = panda();
  int lowered = 0;
  for (unsigned seed = 1; seed <= 6; ++seed) {
    MassReductionRequest r;
    r.q0 = configuration(model, seed);
    r.u = seed % 2 ? Vec3(1, 0.3, -0.2) : Vec3(0, 0, -1);
    r.p_EP = seed % 3 ? Vec3(0, 0, 0.1) : Vec3::Zero();
    r.region = "chest";
    const MassReductionOptions o;
    const MassReduction m = minimize_reflected_mass(model, r, o);
    const std::string label = "seed " + std::to_string(seed);
    // Pose within the stated tolerance (measured independently) and the reported errors true.
    Workspace ws(model);
    forward_kinematics(model, ws, r.q0);
    const auto [dp, dr] = pose_error(model, m.q, ws.X_WE);
    EXPECT_LE(dp, o.position_tolerance_m) << label;
    EXPECT_LE(dr, o.orientation_tolerance_rad) << label;
    EXPECT_NEAR(m.position_error_m, dp, 1e-12) << label;
    EXPECT_NEAR(m.orientation_error_rad, dr, 1e-12) << label;
    for (int i = 0; i < model.dof(); ++i) {
      EXPECT_GE(m.q[i], model.dof_at(i).lower) << label;
      EXPECT_LE(m.q[i], model.dof_at(i).upper) << label;
    }
    // Masses reproduce, never rise, and the safe velocity follows from them.
    EXPECT_EQ(m.mass_before_kg, mass_at(model, r.q0, r.p_EP, r.u)) << label;
    EXPECT_EQ(m.mass_after_kg, mass_at(model, m.q, r.p_EP, r.u)) << label;
    EXPECT_LE(m.mass_after_kg, m.mass_before_kg) << label;
    lowered += m.mass_after_kg < 0.95 * m.mass_before_kg;
    std::printf(
        "%s: %.4g kg -> %.4g kg (pose error %.2g m, %.2g rad), chest transient "
        "%.4g -> %.4g m/s\n",
        label.c_str(), m.mass_before_kg, m.mass_after_kg, dp, dr, m.safe_before.v_max_m_per_s,
        m.safe_after.v_max_m_per_s);
    EXPECT_EQ(m.safe_before.v_max_m_per_s,
              safe_velocity(m.mass_before_kg, "chest", ContactType::kTransient).v_max_m_per_s);
    EXPECT_EQ(m.safe_after.v_max_m_per_s,
              safe_velocity(m.mass_after_kg, "chest", ContactType::kTransient).v_max_m_per_s);
    EXPECT_GE(m.safe_velocity_gain_mps, 0.0) << label;
    EXPECT_EQ(m.safe_velocity_gain_mps, m.safe_after.v_max_m_per_s - m.safe_before.v_max_m_per_s);
    EXPECT_GT(m.traced_points, 0) << label;
    EXPECT_GT(m.evaluations, 0) << label;
  }
  EXPECT_GE(lowered, 2);  // measured: 0.6 % to 34 % lower, 3 of the 6 by more than 5 %
}

TEST(Redundancy, AtLeastAsGoodAsDenseSelfMotionSampling) {
  // 20000 random self-motion steps per case; the optimiser must not be beaten by more than
  // round-off (relative 1e-9).
  const Model& model = panda();
  for (unsigned seed : {11u, 12u, 13u}) {
    MassReductionRequest r;
    r.q0 = configuration(model, seed);
    r.u = seed == 12 ? Vec3(0, 1, 0) : Vec3(-1, 0.5, 0.5);
    r.p_EP = seed == 13 ? Vec3(0.02, 0, 0.12) : Vec3::Zero();
    const MassReduction m = minimize_reflected_mass(model, r);
    const double sampled = random_self_motion_minimum(model, r.q0, r.p_EP, r.u, 20000, seed);
    EXPECT_LE(m.mass_after_kg, sampled * (1 + 1e-9))
        << "seed " << seed << ": before " << m.mass_before_kg << ", optimised " << m.mass_after_kg
        << ", random self-motion " << sampled;
    std::printf(
        "seed %u: before %.6g kg, optimised %.6g kg, best of 20000 random self-motion "
        "steps %.6g kg\n",
        seed, m.mass_before_kg, m.mass_after_kg, sampled);
  }
}

TEST(Redundancy, Deterministic) {
  const Model& model = panda();
  MassReductionRequest r;
  r.q0 = configuration(model, 4);
  r.u = Vec3(0.2, -1, 0.1);
  r.region = "hand_fingers";
  r.contact = ContactType::kQuasiStatic;
  const MassReduction a = minimize_reflected_mass(model, r);
  const MassReduction b = minimize_reflected_mass(model, r);
  EXPECT_EQ(std::memcmp(a.q.data(), b.q.data(), sizeof(double) * a.q.size()), 0);
  EXPECT_EQ(a.mass_after_kg, b.mass_after_kg);
  EXPECT_EQ(a.evaluations, b.evaluations);
  EXPECT_EQ(a.traced_points, b.traced_points);
}

TEST(Redundancy, LocalSearchAloneAndCobyla) {
  // Without tracing, the local search still keeps the pose and never raises the mass.
  const Model& model = panda();
  MassReductionRequest r;
  r.q0 = configuration(model, 2);
  Workspace ws(model);
  forward_kinematics(model, ws, r.q0);
  for (RefineAlgorithm algorithm : {RefineAlgorithm::kSlsqp, RefineAlgorithm::kCobyla}) {
    MassReductionOptions o;
    o.trace_steps = 0;
    o.algorithm = algorithm;
    const MassReduction m = minimize_reflected_mass(model, r, o);
    EXPECT_EQ(m.traced_points, 0);
    EXPECT_LE(m.mass_after_kg, m.mass_before_kg);
    const auto [dp, dr] = pose_error(model, m.q, ws.X_WE);
    EXPECT_LE(dp, o.position_tolerance_m);
    EXPECT_LE(dr, o.orientation_tolerance_rad);
  }
}

TEST(Redundancy, ProjectionReachesThePose) {
  const Model& model = panda();
  Workspace ws(model);
  const VecX q0 = configuration(model, 8);
  forward_kinematics(model, ws, q0);
  const Pose target = ws.X_WE;
  VecX q = q0;
  q[2] += 0.05;
  q[5] -= 0.03;
  ASSERT_TRUE(project_to_pose(model, ws, target, q));
  const auto [dp, dr] = pose_error(model, q, target);
  EXPECT_LT(dp, 1e-12);
  EXPECT_LT(dr, 1e-11);
}

TEST(Redundancy, BadInputNamesTheField) {
  const Model& model = panda();
  auto message = [&](MassReductionRequest r, MassReductionOptions o = {}) {
    try {
      minimize_reflected_mass(model, r, o);
    } catch (const InvalidInput& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  MassReductionRequest r;
  r.q0 = configuration(model, 1);
  MassReductionRequest bad = r;
  bad.q0[3] = 0.5;  // panda_joint4 is within [-3.0718, -0.0698]
  EXPECT_THAT(message(bad), HasSubstr("q0[3] = 0.5 is outside the limits"));
  bad = r;
  bad.q0.resize(6);
  EXPECT_THAT(message(bad), HasSubstr("q0"));
  bad = r;
  bad.u = Vec3::Zero();
  EXPECT_THAT(message(bad), HasSubstr("u = (0, 0, 0)"));
  bad = r;
  bad.region = "elbow";
  EXPECT_THAT(message(bad), HasSubstr("elbow"));
  bad = r;
  bad.p_EP = Vec3(NAN, 0, 0);
  EXPECT_THAT(message(bad), HasSubstr("p_EP"));
  MassReductionOptions o;
  o.position_tolerance_m = 0;
  EXPECT_THAT(message(r, o), HasSubstr("position_tolerance_m = 0"));
  o = {};
  o.algorithm = RefineAlgorithm::kMma;
  EXPECT_THAT(message(r, o), HasSubstr("has no equality constraints"));
}

TEST(Redundancy, Cancellation) {
  std::atomic<bool> cancel{true};
  MassReductionRequest r;
  r.q0 = configuration(panda(), 3);
  MassReductionOptions o;
  o.cancel = &cancel;
  EXPECT_THROW(minimize_reflected_mass(panda(), r, o), Cancelled);
  o.trace_steps = 0;
  EXPECT_THROW(minimize_reflected_mass(panda(), r, o), Cancelled);
}

}  // namespace
}  // namespace safetymap
