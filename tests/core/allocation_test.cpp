// Evaluating a configuration allocates nothing once the Workspace exists: malloc is counted.
#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <cstdlib>

#include "core/dynamics/dynamics.hpp"
#include "core/model/urdf_loader.hpp"
#include "core/payload/payload_shape.hpp"
#include "tests/support/allocation_counter.hpp"
#include "tests/support/random_robot.hpp"

namespace safetymap {
namespace {

TEST(Allocation, ComputeDynamicsAllocatesNothing) {
  testing::RandomRobotGenerator gen(11);
  for (int dof : {2, 6, 7, 8}) {
    testing::RandomRobotOptions options;
    options.dof = dof;
    const testing::RandomRobot robot = gen.make(options);
    const Model model = testing::load_random_robot(robot);
    Workspace ws(model);
    VecX q = VecX::Constant(dof, 0.3);
    Mat6X J_WP(6, dof);
    compute_dynamics(model, ws, q);  // warm-up outside the counted region
    testing::AllocationWindow window;
    for (int k = 0; k < 100; ++k) {
      q[0] = 0.01 * k;
      compute_dynamics(model, ws, q);
      point_jacobian(ws, Vec3(0.1, 0.0, 0.05), J_WP);
      const Mat6 K_pseudo_P =
          shift_pseudo_kinetic_energy(ws.K_pseudo, ws.X_WE.R * Vec3(0.1, 0.0, 0.05));
      const ReflectedMass m = reflected_mass(K_pseudo_P, Vec3::UnitX());
      ASSERT_GT(m.mass_kg, 0.0);
    }
    window.close();
    EXPECT_EQ(window.count(), 0) << "dof " << dof;
  }
}

TEST(Allocation, LeadingPointAllocatesNothing) {
  const PayloadShape shapes[] = {
      {BoxShape{Vec3(0.1, 0.0, 0.05), Vec3(0.05, 0.02, 0.03), Mat3::Identity()}},
      {CylinderShape{Vec3(0.0, 0.0, 0.1), Vec3::UnitZ(), 0.04, 0.06}},
      {SphereShape{Vec3(0.01, 0.02, 0.03), 0.05}},
      {HullShape{{Vec3::Zero(), Vec3(0.1, 0.0, 0.0), Vec3(0.0, 0.2, 0.0), Vec3(0.0, 0.0, 0.3)}}},
  };
  const Mat3 R_WE = Eigen::AngleAxisd(0.7, Vec3(1.0, 2.0, 3.0).normalized()).toRotationMatrix();
  double sum = 0.0;
  testing::AllocationWindow window;
  for (int k = 0; k < 100; ++k) {
    for (const PayloadShape& shape : shapes) {
      sum += leading_point(shape, R_WE, Vec3(1.0, 0.01 * k - 0.5, 0.3)).sum();
    }
  }
  window.close();
  EXPECT_EQ(window.count(), 0);
  EXPECT_TRUE(std::isfinite(sum));
}

TEST(Allocation, CounterSeesAllocations) {
  // The counter itself works: a vector allocation is seen.
  testing::AllocationWindow window;
  VecX v(1000);
  v.setZero();
  window.close();
  EXPECT_GE(window.count(), 1);
}

}  // namespace
}  // namespace safetymap
