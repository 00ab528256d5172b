// Forward kinematics and Jacobians against central finite differences, on random chains.
#include <gtest/gtest.h>

#include <functional>
#include <stdexcept>

#include "core/common/error.hpp"
#include "core/dynamics/dynamics.hpp"
#include "core/kinematics/kinematics.hpp"
#include "core/model/urdf_loader.hpp"
#include "core/refine/gradients.hpp"
#include "tests/support/random_robot.hpp"

namespace safetymap {
namespace {

using testing::random_configuration;

// Angular velocity from two rotations a small step apart: log(R+ R-^T) / (2h).
Vec3 angular_rate(const Mat3& R_plus, const Mat3& R_minus, double step) {
  const Eigen::AngleAxisd aa(R_plus * R_minus.transpose());
  return aa.axis() * aa.angle() / (2.0 * step);
}

TEST(Kinematics, JacobianMatchesFiniteDifferencesOnRandomChains) {
  testing::RandomRobotGenerator gen(20261214);
  constexpr double kStep = 1e-6;
  // Central differences: truncation O(h^2) ~ 1e-12, round-off ~ 1e-16/h ~ 1e-10.
  constexpr double kTol = 1e-8;
  for (int trial = 0; trial < 60; ++trial) {
    testing::RandomRobotOptions options;
    options.dof = 2 + trial % 7;
    const testing::RandomRobot robot = gen.make(options);
    const Model model = testing::load_random_robot(robot);
    ASSERT_EQ(model.dof(), options.dof);
    Workspace ws(model);
    const VecX q = random_configuration(model, gen);
    const Vec3 p_EP(gen.uniform(-0.2, 0.2), gen.uniform(-0.2, 0.2), gen.uniform(-0.2, 0.2));
    forward_kinematics(model, ws, q);
    tip_jacobian(model, ws);
    Mat6X J_WP;
    point_jacobian(ws, p_EP, J_WP);
    const Mat6X J_WE = ws.J_WE;
    for (int i = 0; i < model.dof(); ++i) {
      VecX q_plus = q, q_minus = q;
      q_plus[i] += kStep;
      q_minus[i] -= kStep;
      forward_kinematics(model, ws, q_plus);
      const Pose X_plus = ws.X_WE;
      forward_kinematics(model, ws, q_minus);
      const Pose X_minus = ws.X_WE;
      const Vec3 v_E = (X_plus.p - X_minus.p) / (2 * kStep);
      const Vec3 v_P = (X_plus.apply(p_EP) - X_minus.apply(p_EP)) / (2 * kStep);
      const Vec3 w = angular_rate(X_plus.R, X_minus.R, kStep);
      EXPECT_LT((J_WE.col(i).head<3>() - v_E).norm(), kTol) << "trial " << trial << " joint " << i;
      EXPECT_LT((J_WE.col(i).tail<3>() - w).norm(), kTol) << "trial " << trial << " joint " << i;
      EXPECT_LT((J_WP.col(i).head<3>() - v_P).norm(), kTol) << "trial " << trial << " joint " << i;
      EXPECT_LT((J_WP.col(i).tail<3>() - w).norm(), kTol) << "trial " << trial << " joint " << i;
    }
  }
}

TEST(Kinematics, TwistShiftMatchesPointJacobian) {
  testing::RandomRobotGenerator gen(7);
  const testing::RandomRobot robot = gen.make({});
  const Model model = testing::load_random_robot(robot);
  Workspace ws(model);
  forward_kinematics(model, ws, random_configuration(model, gen));
  tip_jacobian(model, ws);
  const Vec3 p_EP(0.1, -0.05, 0.2);
  Mat6X J_WP;
  point_jacobian(ws, p_EP, J_WP);
  const Mat6X shifted = twist_shift(ws.X_WE.R * p_EP) * ws.J_WE;
  EXPECT_LT((shifted - J_WP).norm(), 1e-14);
}

TEST(Kinematics, RejectsBadConfiguration) {
  testing::RandomRobotGenerator gen(3);
  testing::RandomRobotOptions options;
  options.dof = 3;
  options.allow_off_path = false;
  const Model model = load_urdf_string(gen.make(options).urdf);
  Workspace ws(model);
  try {
    forward_kinematics(model, ws, VecX::Zero(2));
    FAIL();
  } catch (const InvalidInput& e) {
    EXPECT_STREQ(e.what(), "q has 2 values but the robot has 3 joints");
  }
  VecX q = VecX::Zero(3);
  q[1] = std::nan("");
  try {
    forward_kinematics(model, ws, q);
    FAIL();
  } catch (const InvalidInput& e) {
    EXPECT_STREQ(e.what(), "q[1] (joint 'joint2') = nan is not finite");
  }
}

// A Workspace made for another model is refused on entry to every function that writes it
// (unchecked, the larger model would write past the smaller workspace's arrays).
TEST(Kinematics, WorkspaceOfAnotherModelThrows) {
  testing::RandomRobotGenerator gen(5);
  testing::RandomRobotOptions options;
  options.allow_off_path = false;
  options.dof = 3;
  const Model small = load_urdf_string(gen.make(options).urdf);
  options.dof = 7;
  const Model large = load_urdf_string(gen.make(options).urdf);
  Workspace ws_small(small);
  Workspace ws_large(large);
  const VecX q = VecX::Zero(7);
  const std::string message = "workspace sized for 3 joints used with model '" + large.name() +
                              "' of 7 joints (make one Workspace per model)";
  auto expect_refused = [&](const std::function<void()>& call) {
    try {
      call();
      ADD_FAILURE() << "a mismatched workspace was accepted";
    } catch (const std::logic_error& e) {
      EXPECT_EQ(std::string(e.what()), message);
    }
  };
  expect_refused([&] { forward_kinematics(large, ws_small, q); });
  expect_refused([&] { tip_jacobian(large, ws_small); });
  expect_refused([&] { mass_matrix(large, ws_small); });
  expect_refused([&] { pseudo_kinetic_energy(large, ws_small); });
  expect_refused([&] { compute_dynamics(large, ws_small, q); });
  GradientWorkspace gws_small(small);
  try {
    mass_matrix_derivative(large, ws_large, gws_small);
    ADD_FAILURE() << "a mismatched gradient workspace was accepted";
  } catch (const std::logic_error& e) {
    EXPECT_EQ(std::string(e.what()), "gradient workspace sized for 3 joints used with model '" +
                                         large.name() + "' of 7 joints");
  }
  EXPECT_THROW(point_jacobian_derivative(large, ws_large, Vec3::Zero(), gws_small),
               std::logic_error);
  // The matching pair still works.
  compute_dynamics(large, ws_large, q);
  EXPECT_TRUE(ws_large.K_pseudo.allFinite());
}

// Forward kinematics turns two columns for an axis along +-x, y or z (Model::coordinate_axis);
// the reference composes the axis-angle rotation of every joint, as for any other axis. Random
// chains with coordinate axes only (either sign), revolute and prismatic joints. Tolerance
// 1e-14: the rotation's third column is exact there, the reference's carries (1 - c) + c.
TEST(Kinematics, CoordinateAxesGiveTheAxisAngleRotation) {
  testing::RandomRobotGenerator gen(20261225);
  int coordinate = 0;
  for (int trial = 0; trial < 40; ++trial) {
    testing::RandomRobotOptions options;
    options.dof = 2 + trial % 6;
    options.axis_aligned_only = true;
    const testing::RandomRobot robot = gen.make(options);
    const Model model = testing::load_random_robot(robot);
    Workspace ws(model);
    const VecX q = random_configuration(model, gen);
    forward_kinematics(model, ws, q);
    Pose X_WB;
    for (int i = 0; i < model.dof(); ++i) {
      const Dof& d = model.dof_at(i);
      const int axis = model.coordinate_axis(i);
      ASSERT_NE(axis, 0) << d.axis.transpose();
      EXPECT_EQ(d.axis[std::abs(axis) - 1], axis > 0 ? 1.0 : -1.0);
      ++coordinate;
      X_WB = X_WB * d.X_parent_joint;
      const Vec3 a_W = X_WB.R * d.axis;
      EXPECT_LT((ws.a_WJ.col(i) - a_W).norm(), 1e-14) << "trial " << trial << " joint " << i;
      if (d.type == JointType::kRevolute) {
        X_WB.R = X_WB.R * Eigen::AngleAxisd(q[i], d.axis).toRotationMatrix();
      } else {
        X_WB.p += a_W * q[i];
      }
      const Pose& got = ws.X_WB[static_cast<std::size_t>(i)];
      EXPECT_LT((got.R - X_WB.R).cwiseAbs().maxCoeff(), 1e-14)
          << "trial " << trial << " joint " << i;
      EXPECT_LT((got.p - X_WB.p).norm(), 1e-14) << "trial " << trial << " joint " << i;
    }
  }
  EXPECT_GT(coordinate, 100);
  // Any other axis is not a coordinate axis.
  testing::RandomRobotOptions options;
  options.dof = 3;
  for (int trial = 0; trial < 10; ++trial) {
    const testing::RandomRobot robot = gen.make(options);
    const Model model = testing::load_random_robot(robot);
    for (int i = 0; i < model.dof(); ++i) {
      const Vec3& a = model.dof_at(i).axis;
      const bool along =
          (a.cwiseAbs().array() == 1.0).count() == 1 && (a.array() == 0.0).count() == 2;
      EXPECT_EQ(model.coordinate_axis(i) != 0, along) << a.transpose();
    }
  }
}

}  // namespace
}  // namespace safetymap
