// The time-optimal solver allocates nothing per grid point: malloc is counted, and the count does
// not depend on the grid size.
#include <gtest/gtest.h>

#include <atomic>
#include <cstdlib>

#include "engine/time_optimal.hpp"
#include "tests/support/allocation_counter.hpp"
#include "tests/support/shipped_robots.hpp"

namespace safetymap::engine {
namespace {

VecX vec(std::initializer_list<double> values) {
  VecX v(static_cast<Eigen::Index>(values.size()));
  Eigen::Index i = 0;
  for (double x : values) v[i++] = x;
  return v;
}

long allocations(const Model& model, int grid, int threads, int& passes) {
  TimeOptimalRequest r;
  r.path.waypoints = {{0.0, vec({0.0, 0.3, -0.5, 0.0, 0.4, 0.0}), std::nullopt},
                      {0.6, vec({0.3, 0.4, -0.6, 0.2, 0.4, 0.1}), std::nullopt},
                      {1.2, vec({0.9, 0.6, -0.9, 0.5, 0.2, 0.4}), std::nullopt},
                      {2.0, vec({1.5, 0.8, -1.2, 0.9, -0.1, 0.8}), std::nullopt}};
  r.path.iso.regions = {"chest"};
  r.path.payload = safetymap::testing::paper_payload("ignored");
  r.path.points.push_back({PointOfInterest{"tool", Vec3(0.0, 0.0, 0.15)}, {}});
  r.acceleration_limits = VecX::Constant(6, 4.0);
  r.grid_points = grid;
  r.output_period_s = 0.01;
  r.threads = threads;
  Workspace ws(model);
  safetymap::testing::AllocationWindow window;
  const TimeOptimalTrajectory t = time_optimal_trajectory(model, ws, r);
  window.close();
  passes = t.passes;
  EXPECT_TRUE(t.converged);
  return window.count();
}

TEST(TimeOptimalAllocation, DoesNotGrowWithTheGrid) {
  const Model& puma = safetymap::testing::shipped_model("puma560");
  int passes = 0;
  // The first thread a process starts allocates once (the C++ runtime's own state): started
  // before counting.
  allocations(puma, 300, 2, passes);
  for (int threads : {1, 2}) {
    int passes_small = 0, passes_large = 0;
    const long small = allocations(puma, 300, threads, passes_small);
    const long large = allocations(puma, 3000, threads, passes_large);
    std::cout << threads << " thread(s): " << small << " allocations at N = 300 (" << passes_small
              << " solves), " << large << " at N = 3000 (" << passes_large << " solves)\n";
    EXPECT_EQ(small, large) << threads << " thread(s)";
  }
}

}  // namespace
}  // namespace safetymap::engine
