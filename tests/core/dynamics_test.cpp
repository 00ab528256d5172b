// Mass matrix, pseudo kinetic energy and reflected mass against independent computations:
// Orocos KDL, the kinetic-energy identity, explicit inverses and closed-form arms.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <urdf_parser/urdf_parser.h>
#include <Eigen/Eigenvalues>
#include <Eigen/LU>

#include "core/common/error.hpp"
#include "core/dynamics/dynamics.hpp"
#include "core/model/urdf_loader.hpp"
#include "tests/support/kdl_reference.hpp"
#include "tests/support/random_robot.hpp"

namespace safetymap {
namespace {

using ::testing::HasSubstr;

using testing::random_configuration;

double relative_error(const MatX& a, const MatX& b) {
  return (a - b).norm() / b.norm();
}

TEST(Dynamics, MassMatrixEqualsKdlOnRandomChains) {
  testing::RandomRobotGenerator gen(42);
  // KDL and CRBA differ only by round-off: relative Frobenius error below 1e-12.
  for (int trial = 0; trial < 80; ++trial) {
    testing::RandomRobotOptions options;
    options.dof = 2 + trial % 7;
    options.allow_off_path = false;  // KDL's chain drops bodies hanging off the path
    const testing::RandomRobot robot = gen.make(options);
    const Model model = load_urdf_string(robot.urdf);
    const testing::KdlReference kdl(robot.urdf, "base", robot.tip_link);
    ASSERT_EQ(kdl.dof(), model.dof());
    Workspace ws(model);
    for (int k = 0; k < 5; ++k) {
      const VecX q = random_configuration(model, gen);
      compute_dynamics(model, ws, q);
      EXPECT_LT(relative_error(ws.M, kdl.mass_matrix(q)), 1e-12) << "trial " << trial;
      EXPECT_LT(relative_error(ws.J_WE, kdl.jacobian(q)), 1e-12) << "trial " << trial;
      EXPECT_LT((ws.M - ws.M.transpose()).norm(), 1e-15 * ws.M.norm());
      EXPECT_GT(Eigen::SelfAdjointEigenSolver<MatX>(ws.M).eigenvalues().minCoeff(), 0.0);
    }
  }
}

// 1/2 qd^T M qd equals the sum of the link kinetic energies, with every link's velocity taken
// by central differences of KDL's tree forward kinematics (bodies off the path included).
TEST(Dynamics, KineticEnergyIdentityWithOffPathBodies) {
  testing::RandomRobotGenerator gen(99);
  int with_off_path = 0;
  for (int trial = 0; trial < 40; ++trial) {
    testing::RandomRobotOptions options;
    options.dof = 2 + trial % 7;
    const testing::RandomRobot robot = gen.make(options);
    with_off_path += robot.has_off_path;
    const Model model = testing::load_random_robot(robot);
    const testing::KdlReference kdl(robot.urdf, "base", robot.tip_link);
    const urdf::ModelInterfaceSharedPtr parsed = urdf::parseURDF(robot.urdf);
    KDL::TreeFkSolverPos_recursive fk(kdl.tree());
    const VecX q = random_configuration(model, gen);
    VecX qd(model.dof());
    for (int i = 0; i < model.dof(); ++i) qd[i] = gen.uniform(-1, 1);
    // Tree joint array: path joints from q, off-path joints held at 0.
    auto tree_q = [&](double t) {
      KDL::JntArray jq(kdl.tree().getNrOfJoints());
      jq.data.setZero();
      for (const auto& [name, element] : kdl.tree().getSegments()) {
        const KDL::Segment& seg = element.segment;
        for (int i = 0; i < model.dof(); ++i) {
          if (seg.getJoint().getName() == model.dof_at(i).joint_name) {
            jq(element.q_nr) = q[i] + t * qd[i];
          }
        }
      }
      return jq;
    };
    constexpr double h = 1e-5;
    const KDL::JntArray q_plus = tree_q(h), q_minus = tree_q(-h), q_zero = tree_q(0);
    double energy = 0.0;
    for (const auto& [name, link] : parsed->links_) {
      if (!link->inertial || name == "base") continue;
      KDL::Frame F_plus, F_minus, F_zero;
      ASSERT_GE(fk.JntToCart(q_zero, F_zero, name), 0);
      ASSERT_GE(fk.JntToCart(q_plus, F_plus, name), 0);
      ASSERT_GE(fk.JntToCart(q_minus, F_minus, name), 0);
      auto to_pose = [](const KDL::Frame& F) {
        Pose X;
        for (int r = 0; r < 3; ++r) {
          X.p[r] = F.p(r);
          for (int c = 0; c < 3; ++c) X.R(r, c) = F.M(r, c);
        }
        return X;
      };
      const Pose Xp = to_pose(F_plus), Xm = to_pose(F_minus);
      const urdf::Inertial& in = *link->inertial;
      const Vec3 c(in.origin.position.x, in.origin.position.y, in.origin.position.z);
      const Eigen::Quaterniond rot(in.origin.rotation.w, in.origin.rotation.x, in.origin.rotation.y,
                                   in.origin.rotation.z);
      Mat3 I;
      I << in.ixx, in.ixy, in.ixz, in.ixy, in.iyy, in.iyz, in.ixz, in.iyz, in.izz;
      const Mat3 I_link = rot.toRotationMatrix() * I * rot.toRotationMatrix().transpose();
      const Vec3 v_c = (Xp.apply(c) - Xm.apply(c)) / (2 * h);
      const Eigen::AngleAxisd aa(Xp.R * Xm.R.transpose());
      const Vec3 w = aa.axis() * aa.angle() / (2 * h);
      const Mat3 R_mid = to_pose(F_zero).R;
      energy +=
          0.5 * in.mass * v_c.squaredNorm() + 0.5 * w.dot(R_mid * I_link * R_mid.transpose() * w);
    }
    Workspace ws(model);
    compute_dynamics(model, ws, q);
    const double ours = 0.5 * qd.dot(ws.M * qd);
    // Central differences: O(h^2) = 1e-10 truncation, ~1e-11 round-off: tolerance 1e-8.
    EXPECT_NEAR(ours, energy, 1e-8 * energy) << "trial " << trial;
  }
  EXPECT_GT(with_off_path, 10);
}

TEST(Dynamics, PseudoKineticEnergyEqualsExplicitInverse) {
  testing::RandomRobotGenerator gen(5);
  for (int trial = 0; trial < 50; ++trial) {
    testing::RandomRobotOptions options;
    options.dof = 2 + trial % 7;
    const testing::RandomRobot robot = gen.make(options);
    const Model model = testing::load_random_robot(robot);
    Workspace ws(model);
    compute_dynamics(model, ws, random_configuration(model, gen));
    const Mat6 reference = ws.J_WE * ws.M.inverse() * ws.J_WE.transpose();
    EXPECT_LT((ws.K_pseudo - reference).norm(), 1e-10 * reference.norm()) << "trial " << trial;
    EXPECT_LT((ws.K_pseudo - ws.K_pseudo.transpose()).norm(), 1e-14 * reference.norm());
  }
}

// The translational block at a point, against the whole 6x6 shift and against the point's own
// Jacobian (J_P M^-1 J_P^T, a second algorithm); relative tolerance 1e-12.
TEST(Dynamics, TranslationalBlockAtAPointEqualsTheShiftAndThePointJacobian) {
  testing::RandomRobotGenerator gen(51);
  for (int trial = 0; trial < 40; ++trial) {
    testing::RandomRobotOptions options;
    options.dof = 2 + trial % 7;
    const testing::RandomRobot robot = gen.make(options);
    const Model model = testing::load_random_robot(robot);
    Workspace ws(model);
    compute_dynamics(model, ws, random_configuration(model, gen));
    const Vec3 r_W(gen.uniform(-0.4, 0.4), gen.uniform(-0.4, 0.4), gen.uniform(-0.4, 0.4));
    const Mat3 block = translational_block_at(ws.K_pseudo, r_W);
    const Mat3 shifted = shift_pseudo_kinetic_energy(ws.K_pseudo, r_W).topLeftCorner<3, 3>();
    Mat6X J_WP;
    point_jacobian(ws, ws.X_WE.R.transpose() * r_W, J_WP);
    const Mat3 direct = J_WP.topRows<3>() * ws.M.inverse() * J_WP.topRows<3>().transpose();
    EXPECT_LT((block - shifted).norm(), 1e-12 * shifted.norm()) << "trial " << trial;
    EXPECT_LT((block - direct).norm(), 1e-10 * direct.norm()) << "trial " << trial;
    const Vec3 u = gen.random_unit();
    const ReflectedMass from_block = reflected_mass_of_block(block, u);
    const ReflectedMass from_shift =
        reflected_mass(shift_pseudo_kinetic_energy(ws.K_pseudo, r_W), u);
    EXPECT_EQ(from_block.reachable, from_shift.reachable);
    EXPECT_NEAR(from_block.mass_kg, from_shift.mass_kg, 1e-12 * from_shift.mass_kg);
  }
}

// One revolute joint about z, point mass m at l on x, rotational inertia Ic about z.
std::string pendulum_urdf(double m, double l, double Ic, double L) {
  std::ostringstream x;
  x << "<robot name='pendulum'><link name='base'/><link name='arm'><inertial><origin xyz='" << l
    << " 0 0'/><mass value='" << m << "'/><inertia ixx='0' ixy='0' ixz='0' iyy='0' iyz='0' izz='"
    << Ic << "'/></inertial></link><joint name='j' type='revolute'><parent link='base'/>"
    << "<child link='arm'/><axis xyz='0 0 1'/><limit lower='-3' upper='3' effort='1' "
    << "velocity='1'/></joint><link name='tip'/><joint name='t' type='fixed'><parent "
    << "link='arm'/><child link='tip'/><origin xyz='" << L << " 0 0'/></joint></robot>";
  return x.str();
}

TEST(Dynamics, PendulumReflectedMassClosedForm) {
  const double m = 2.0, l = 0.3, Ic = 0.05, L = 0.5;
  const Model model = load_urdf_string(pendulum_urdf(m, l, Ic, L));
  Workspace ws(model);
  compute_dynamics(model, ws, VecX::Zero(1));
  EXPECT_NEAR(ws.M(0, 0), Ic + m * l * l, 1e-15);
  // Along the tangent the tip feels M / L^2; along the arm it cannot move at all.
  const ReflectedMass tangent = reflected_mass(ws.K_pseudo, Vec3::UnitY());
  EXPECT_TRUE(tangent.reachable);
  EXPECT_NEAR(tangent.mass_kg, (Ic + m * l * l) / (L * L), 1e-13);
  const ReflectedMass radial = reflected_mass(ws.K_pseudo, Vec3::UnitX());
  EXPECT_FALSE(radial.reachable);
  EXPECT_TRUE(std::isinf(radial.mass_kg));
  // At a point r along the arm from the tip, the tangential mass is M / (L + r)^2.
  const Mat6 K_pseudo_P = shift_pseudo_kinetic_energy(ws.K_pseudo, Vec3(0.1, 0, 0));
  EXPECT_NEAR(reflected_mass(K_pseudo_P, Vec3::UnitY()).mass_kg, (Ic + m * l * l) / (0.36), 1e-13);
}

TEST(Dynamics, TwoLinkPlanarArmClosedForm) {
  // Point masses m1 at the end of link 1 and m2 at the tip, q = (0, pi/2): the tip feels m2
  // along x (only joint 2 moves it that way) and m1 + m2 along y (derived by hand in the PR).
  const double m1 = 3.0, m2 = 1.5, l1 = 0.4, l2 = 0.3;
  std::ostringstream x;
  x << "<robot name='planar'><link name='base'/>"
    << "<joint name='j1' type='revolute'><parent link='base'/><child link='l1'/><axis xyz='0 0 "
       "1'/><limit lower='-3' upper='3' effort='1' velocity='1'/></joint>"
    << "<link name='l1'><inertial><origin xyz='" << l1 << " 0 0'/><mass value='" << m1
    << "'/><inertia ixx='0' ixy='0' ixz='0' iyy='0' iyz='0' izz='0'/></inertial></link>"
    << "<joint name='j2' type='revolute'><parent link='l1'/><child link='l2'/><origin xyz='" << l1
    << " 0 0'/><axis xyz='0 0 1'/><limit lower='-3' upper='3' effort='1' "
    << "velocity='1'/></joint><link name='l2'><inertial><origin xyz='" << l2
    << " 0 0'/><mass value='" << m2
    << "'/><inertia ixx='0' ixy='0' ixz='0' iyy='0' iyz='0' izz='0'/></inertial></link>"
    << "<joint name='jt' type='fixed'><parent link='l2'/><child link='tip'/><origin xyz='" << l2
    << " 0 0'/></joint><link name='tip'/></robot>";
  const Model model = load_urdf_string(x.str());
  Workspace ws(model);
  compute_dynamics(model, ws, Eigen::Vector2d(0.0, M_PI / 2));
  EXPECT_NEAR(reflected_mass(ws.K_pseudo, Vec3::UnitX()).mass_kg, m2, 1e-12);
  EXPECT_NEAR(reflected_mass(ws.K_pseudo, Vec3::UnitY()).mass_kg, m1 + m2, 1e-12);
  EXPECT_FALSE(reflected_mass(ws.K_pseudo, Vec3::UnitZ()).reachable);
  // A diagonal direction: 1 / (u^T K_pseudo_vv u) with K_pseudo_vv = diag(1/m2, 1/(m1+m2)) here.
  const Vec3 u = Vec3(1, 1, 0).normalized();
  EXPECT_NEAR(reflected_mass(ws.K_pseudo, u).mass_kg, 1.0 / (0.5 / m2 + 0.5 / (m1 + m2)), 1e-12);
}

TEST(Dynamics, ArmatureAddsToTheDiagonal) {
  const std::string urdf = pendulum_urdf(2.0, 0.3, 0.05, 0.5);
  UrdfOptions options;
  options.overrides["j"].armature = 0.7;
  const Model model = load_urdf_string(urdf, options);
  Workspace ws(model);
  compute_dynamics(model, ws, VecX::Zero(1));
  EXPECT_NEAR(ws.M(0, 0), 0.05 + 2.0 * 0.09 + 0.7, 1e-15);
}

TEST(Dynamics, UnitDirectionValidation) {
  EXPECT_NEAR(unit_direction(Vec3(0, 3, 4)).y(), 0.6, 1e-16);
  try {
    unit_direction(Vec3::Zero(), "u");
    FAIL();
  } catch (const InvalidInput& e) {
    EXPECT_STREQ(e.what(), "u = (0, 0, 0) must be a finite non-zero vector");
  }
  EXPECT_THROW(unit_direction(Vec3(std::nan(""), 0, 1)), InvalidInput);
  EXPECT_THROW(unit_direction(Vec3(INFINITY, 0, 1)), InvalidInput);
  // A length beyond the largest double (2.4e308) still gives the direction, to 1 ulp.
  const Vec3 huge = unit_direction(Vec3(1.7e308, 1.7e308, 0), "direction");
  EXPECT_NEAR(huge.x(), std::sqrt(0.5), 2e-16);
  EXPECT_NEAR(huge.y(), std::sqrt(0.5), 2e-16);
  EXPECT_EQ(huge.z(), 0.0);
  try {
    unit_direction(Vec3(1e-300, 0, 0), "direction");
    FAIL();
  } catch (const InvalidInput& e) {
    EXPECT_STREQ(
        e.what(),
        "direction = (1e-300, 0, 0): its length is below 1e-12, too short to give a direction");
  }
}

TEST(Dynamics, MasslessChainIsReported) {
  const std::string urdf =
      "<robot name='empty'><link name='base'/><link name='a'/><joint name='j' type='revolute'>"
      "<parent link='base'/><child link='a'/><axis xyz='0 0 1'/><limit lower='-1' upper='1' "
      "effort='1' velocity='1'/></joint></robot>";
  const Model model = load_urdf_string(urdf);
  Workspace ws(model);
  try {
    compute_dynamics(model, ws, VecX::Zero(1));
    FAIL();
  } catch (const NotApplicable& e) {
    EXPECT_THAT(e.what(), HasSubstr("mass matrix of 'empty' is not positive definite"));
  }
}

}  // namespace
}  // namespace safetymap
