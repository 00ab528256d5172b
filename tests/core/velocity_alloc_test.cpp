// The velocity solvers must not touch the heap on the hot path (valid input). This executable
// interposes the C allocator (glibc) and counts calls while a window is open.
#include <gtest/gtest.h>

#include <atomic>
#include <cstddef>
#include <cstdlib>
#include <random>
#include <vector>

#include "core/velocity/velocity.hpp"
#include "tests/support/allocation_counter.hpp"

namespace safetymap {
namespace {

using testing::AllocationWindow;

Mat6X random_jacobian(std::mt19937& rng, int n) {
  std::normal_distribution<double> normal(0.0, 1.0);
  Mat6X J(6, n);
  for (Eigen::Index i = 0; i < J.size(); ++i) J.data()[i] = normal(rng);
  return J;
}

TEST(VelocityAllocation, CounterSeesAllocations) {
  long seen = 0;
  {
    AllocationWindow window;
    std::vector<double> v(100);
    v[3] = 1.0;
    seen = window.count();
  }
  EXPECT_GT(seen, 0);
}

TEST(VelocityAllocation, HotPathDoesNotAllocate) {
  std::mt19937 rng(1);
  for (int n : {1, 3, 6, 7, 16, kVelocityMaxDof}) {
    const Mat6X J = random_jacobian(rng, n);
    const Mat6X J_P = random_jacobian(rng, n);
    const Eigen::VectorXd qd_max = Eigen::VectorXd::Constant(n, 1.5);
    const Vec3 u = Vec3(1.0, 2.0, -0.5).normalized();
    const Vec3 axis = Vec3(0.0, 0.6, 0.8);
    VelocitySolver solver;
    double sink = 0.0;
    long allocations = 0;
    {
      AllocationWindow window;
      for (int repeat = 0; repeat < 10; ++repeat) {
        sink += solver.omega_zero(J, qd_max, u).velocity_mps;
        sink += solver.omega_free(J, qd_max, u).velocity_mps;
        sink += solver.omega_axis(J, qd_max, u, axis).velocity_mps;
        const VelocityModes modes = solver.all_modes(J, qd_max, u, axis);
        sink += modes.omega_axis->velocity_mps + modes.pseudo_inverse.velocity_mps;
        sink += lever_arm(J_P, modes.omega_free, u).velocity_mps;
        sink += worst_case_component(J, qd_max, u).velocity_mps;
        sink += pseudo_inverse(J, qd_max, u).velocity_mps;
        sink += max_velocity(OmegaConstraint::kFree, J, qd_max, u).velocity_mps;
        sink += max_velocity_all_modes(J, qd_max, u).omega_zero.velocity_mps;
      }
      allocations = window.count();
    }
    EXPECT_EQ(allocations, 0) << "n = " << n;
    EXPECT_GT(sink, 0.0);
  }
}

}  // namespace
}  // namespace safetymap
