// Analytic derivatives of core/refine against central finite differences on the shipped robots
// and on random chains (prismatic joints and off-path bodies included).
//
// Tolerance: central differences with h = 1e-5 have truncation error ~h^2 |f'''| ~ 1e-10 and
// round-off ~cond(M) eps |f| / h relative to the scale of f; the light wrists of the shipped arms
// give cond(M) up to ~1e4, so round-off reaches ~1e-8 for K_pseudo = J M^-1 J^T (with h = 1e-6 it
// reached 1.8e-7 there). Every check is |analytic - FD| <= 1e-7 * scale, with scale the norm of
// the differentiated quantity (times 1 rad^-1) or of its gradient, whichever is larger.
#include <gtest/gtest.h>

#include <map>
#include <random>

#include "core/common/error.hpp"
#include "core/model/urdf_loader.hpp"
#include "core/refine/gradients.hpp"
#include "tests/support/random_robot.hpp"
#include "tests/support/shipped_robots.hpp"

namespace safetymap {
namespace {

constexpr double kStep = 1e-5;
constexpr double kTol = 1e-7;

const Model& robot(const std::string& name) {
  return testing::shipped_model(name);
}

VecX random_configuration(const Model& model, std::mt19937& rng) {
  VecX q(model.dof());
  for (int i = 0; i < model.dof(); ++i) {
    q[i] =
        std::uniform_real_distribution<double>(model.dof_at(i).lower, model.dof_at(i).upper)(rng);
  }
  return q;
}

/// Central difference of a matrix-valued f along joint k.
template <typename F>
MatX central(const VecX& q, int k, F f) {
  VecX plus = q, minus = q;
  plus[k] += kStep;
  minus[k] -= kStep;
  return (f(plus) - f(minus)) / (2 * kStep);
}

void check_all_derivatives(const Model& model, const VecX& q, const Vec3& p_EP, const Vec3& u,
                           const std::string& label) {
  const int n = model.dof();
  Workspace ws(model), fd_ws(model);
  GradientWorkspace gws(model);
  compute_dynamics(model, ws, q);
  std::vector<Mat6> dK_pseudo;
  pseudo_kinetic_energy_derivative(model, ws, gws, p_EP, dK_pseudo);
  MassGradient mg;
  reflected_mass_gradient(model, ws, gws, p_EP, u, mg);

  auto M_of = [&](const VecX& x) -> MatX {
    compute_dynamics(model, fd_ws, x);
    return fd_ws.M;
  };
  auto J_of = [&](const VecX& x) -> MatX {
    compute_dynamics(model, fd_ws, x);
    Mat6X J;
    point_jacobian(fd_ws, p_EP, J);
    return J;
  };
  auto K_pseudo_of = [&](const VecX& x) -> MatX {
    compute_dynamics(model, fd_ws, x);
    return shift_pseudo_kinetic_energy(fd_ws.K_pseudo, fd_ws.X_WE.R * p_EP);
  };
  auto s_of = [&](const VecX& x) -> MatX {
    const Mat6 K_pseudo = K_pseudo_of(x);
    return MatX::Constant(1, 1, u.dot(K_pseudo.topLeftCorner<3, 3>() * u));
  };
  auto m_of = [&](const VecX& x) -> MatX {
    return MatX::Constant(1, 1, reflected_mass(K_pseudo_of(x), u).mass_kg);
  };
  auto p_of = [&](const VecX& x) -> MatX {
    forward_kinematics(model, fd_ws, x);
    return fd_ws.X_WE.apply(p_EP);
  };
  const MatX J_WP = J_of(q);
  EXPECT_LT((gws.J_WP - J_WP).norm(), 1e-13 * J_WP.norm()) << label;
  const double M_scale = ws.M.norm(), J_scale = J_WP.norm(), K_pseudo_scale = K_pseudo_of(q).norm();
  VecX ds_fd(n), dm_fd(n);
  for (int k = 0; k < n; ++k) {
    const std::string at = label + " joint " + std::to_string(k);
    const MatX dM_fd = central(q, k, M_of);
    const MatX dJ_fd = central(q, k, J_of);
    const MatX dK_pseudo_fd = central(q, k, K_pseudo_of);
    EXPECT_LT((gws.dM_dq[k] - dM_fd).norm(), kTol * std::max(M_scale, dM_fd.norm())) << at;
    EXPECT_LT((gws.dJ_WP_dq[k] - dJ_fd).norm(), kTol * std::max(J_scale, dJ_fd.norm())) << at;
    EXPECT_LT((dK_pseudo[k] - dK_pseudo_fd).norm(),
              kTol * std::max(K_pseudo_scale, dK_pseudo_fd.norm()))
        << at;
    // d p_WP / dq = J_P,v: the gradient of the cuboid constraints.
    const MatX dp_fd = central(q, k, p_of);
    EXPECT_LT((J_WP.col(k).head<3>() - dp_fd).norm(), kTol * J_scale) << at;
    ds_fd[k] = central(q, k, s_of)(0, 0);
    dm_fd[k] = central(q, k, m_of)(0, 0);
  }
  EXPECT_NEAR(mg.inverse_mass, s_of(q)(0, 0), 1e-13 * K_pseudo_scale) << label;
  EXPECT_LT((mg.d_inverse_mass - ds_fd).norm(), kTol * std::max(K_pseudo_scale, ds_fd.norm()))
      << label;
  ASSERT_TRUE(mg.mass.reachable) << label;
  EXPECT_LT((mg.d_mass - dm_fd).norm(), 1e-6 * std::max(mg.mass.mass_kg, dm_fd.norm())) << label;
}

TEST(RefineGradients, ShippedRobotsAgainstFiniteDifferences) {
  std::mt19937 rng(2024);
  for (const std::string name : {"puma560", "panda", "ur5e"}) {
    const Model& model = robot(name);
    for (int trial = 0; trial < 6; ++trial) {
      const VecX q = random_configuration(model, rng);
      const Vec3 p_EP = trial % 2 ? Vec3(0.03, -0.02, 0.1) : Vec3::Zero();
      const Vec3 u = Vec3(std::normal_distribution<double>()(rng), 0.5, -0.3).normalized();
      check_all_derivatives(model, q, p_EP, u, name + " trial " + std::to_string(trial));
    }
  }
}

TEST(RefineGradients, RandomChainsWithPrismaticJointsAndOffPathBodies) {
  testing::RandomRobotGenerator gen(31);
  for (int trial = 0; trial < 16; ++trial) {
    testing::RandomRobotOptions options;
    options.dof = 2 + trial % 7;
    const testing::RandomRobot r = gen.make(options);
    UrdfOptions load;
    load.tip_link = r.tip_link;
    const Model model = load_urdf_string(r.urdf, load);
    VecX q(model.dof());
    for (int i = 0; i < model.dof(); ++i)
      q[i] = gen.uniform(model.dof_at(i).lower, model.dof_at(i).upper);
    Workspace ws(model);
    compute_dynamics(model, ws, q);
    // Use a reachable direction for short chains: the one the tip moves in for qd = 1.
    Vec3 u = (ws.J_WE.topRows<3>() * VecX::Ones(model.dof())).normalized();
    if (!u.allFinite()) u = Vec3::UnitX();
    check_all_derivatives(model, q, Vec3(0.05, 0.0, -0.02), u, "chain " + std::to_string(trial));
  }
}

TEST(RefineGradients, VelocityGradientMatchesFiniteDifferencesWhereSmooth) {
  // The LP value is piecewise smooth: compare only where the saturated set is the same at q and
  // at q +- h for every joint (then the value is smooth over the stencil). Tolerance 1e-6 of
  // the velocity scale (the LP adds ~1e-15 relative noise, amplified by 1 / h).
  std::mt19937 rng(7);
  int compared = 0;
  for (const std::string name : {"puma560", "panda"}) {
    const Model& model = robot(name);
    const VecX qd_max = model.velocity_limits();
    Workspace ws(model), fd_ws(model);
    GradientWorkspace gws(model), fd_gws(model);
    VelocitySolver solver;
    for (int trial = 0; trial < 20; ++trial) {
      const VecX q = random_configuration(model, rng);
      const Vec3 u = Vec3(std::normal_distribution<double>()(rng),
                          std::normal_distribution<double>()(rng), 0.4)
                         .normalized();
      const Vec3 p_EP(0.0, 0.02, 0.08);
      for (OmegaConstraint omega : {OmegaConstraint::kZero, OmegaConstraint::kFree}) {
        forward_kinematics(model, ws, q);
        tip_jacobian(model, ws);
        VelocityGradient g;
        velocity_gradient(omega, model, ws, gws, solver, p_EP, u, qd_max, g);
        if (!g.smooth) continue;
        bool same_set = true;
        VecX fd(model.dof());
        for (int k = 0; k < model.dof() && same_set; ++k) {
          double v[2];
          for (int side = 0; side < 2; ++side) {
            VecX x = q;
            x[k] += side ? kStep : -kStep;
            forward_kinematics(model, fd_ws, x);
            tip_jacobian(model, fd_ws);
            VelocityGradient h;
            velocity_gradient(omega, model, fd_ws, fd_gws, solver, p_EP, u, qd_max, h);
            same_set = same_set && h.result.num_saturated == g.result.num_saturated &&
                       std::equal(h.result.saturated().begin(), h.result.saturated().end(),
                                  g.result.saturated().begin());
            v[side] = h.result.velocity_mps;
          }
          fd[k] = (v[1] - v[0]) / (2 * kStep);
        }
        if (!same_set) continue;
        ++compared;
        EXPECT_LT((g.d_velocity - fd).norm(), 1e-6 * std::max(1.0, fd.norm()))
            << name << " trial " << trial << " omega " << to_string(omega);
      }
    }
  }
  EXPECT_GT(compared, 40);  // most random configurations are smooth points
}

TEST(RefineGradients, RotationErrorJacobian) {
  // e(q) = log(R0^T R(q)) with R0 from a nearby configuration (angles up to ~1 rad).
  std::mt19937 rng(11);
  const Model& model = robot("panda");
  Workspace ws(model);
  for (int trial = 0; trial < 10; ++trial) {
    const VecX q = random_configuration(model, rng);
    VecX q_ref = q;
    for (int i = 0; i < model.dof(); ++i)
      q_ref[i] += 0.15 * std::normal_distribution<double>()(rng);
    forward_kinematics(model, ws, q_ref);
    const Mat3 R0 = ws.X_WE.R;
    auto e_of = [&](const VecX& x) -> MatX {
      forward_kinematics(model, ws, x);
      return rotation_error(R0, ws.X_WE.R);
    };
    const Vec3 e = e_of(q);
    ASSERT_GT(e.norm(), 1e-3);
    // The error vector reproduces the rotation: R0 Exp(e) = R.
    EXPECT_LT(
        (R0 * Eigen::AngleAxisd(e.norm(), e.normalized()).toRotationMatrix() - ws.X_WE.R).norm(),
        1e-13);
    tip_jacobian(model, ws);
    const MatX analytic =
        inverse_right_jacobian(e) * ws.X_WE.R.transpose() * ws.J_WE.bottomRows<3>();
    for (int k = 0; k < model.dof(); ++k) {
      const MatX fd = central(q, k, e_of);
      EXPECT_LT((analytic.col(k) - fd).norm(), kTol) << "trial " << trial << " joint " << k;
    }
  }
  EXPECT_EQ(rotation_error(Mat3::Identity(), Mat3::Identity()), Vec3::Zero());
  // Small angles keep full relative precision.
  const Vec3 tiny(1e-10, -2e-10, 3e-10);
  const Mat3 R = Eigen::AngleAxisd(tiny.norm(), tiny.normalized()).toRotationMatrix();
  EXPECT_LT((rotation_error(Mat3::Identity(), R) - tiny).norm(), 1e-14 * tiny.norm() + 1e-24);
}

TEST(RefineGradients, AxisConstraintIsRejected) {
  const Model& model = robot("puma560");
  Workspace ws(model);
  GradientWorkspace gws(model);
  VelocitySolver solver;
  forward_kinematics(model, ws, VecX::Zero(model.dof()));
  tip_jacobian(model, ws);
  VelocityGradient g;
  EXPECT_THROW(velocity_gradient(OmegaConstraint::kAxis, model, ws, gws, solver, Vec3::Zero(),
                                 Vec3::UnitX(), model.velocity_limits(), g),
               InvalidInput);
}

}  // namespace
}  // namespace safetymap
