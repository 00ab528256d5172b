// The whole-arm figures of one state allocate nothing once the caller's state has been used
// (issue #26): a cell controller's speed limit runs them at every control cycle.
#include <gtest/gtest.h>

#include "core/model/urdf_loader.hpp"
#include "engine/robot_source.hpp"
#include "engine/whole_arm.hpp"
#include "tests/support/allocation_counter.hpp"

namespace safetymap::engine {
namespace {

TEST(WholeArmAllocation, NoAllocationPerState) {
  UrdfOptions options;
  options.links.capsules = {{"link2", 0.1, std::nullopt},
                            {"link3", 0.08, std::array<Vec3, 2>{Vec3::Zero(), Vec3(0, 0, 0.4)}},
                            {"link4", 0.06, std::array<Vec3, 2>{Vec3::Zero(), Vec3(0, 0, 0.1)}},
                            {"link5", 0.05, std::array<Vec3, 2>{Vec3::Zero(), Vec3(0, 0, 0.1)}},
                            {"link6", 0.05, std::array<Vec3, 2>{Vec3::Zero(), Vec3(0, 0, 0.1)}}};
  options.links.regions["link2"] = {"chest", "abdomen"};
  const Model model = load_urdf_file(shipped_robot_path("puma560"), options);
  const LinkPointPlan plan = plan_link_points(model, {"hand_fingers"});
  ASSERT_EQ(plan.points.size(), 10u);
  const std::optional<Payload> payload =
      Payload{2.0, Vec3(0, 0, 0.05), Mat3::Zero(), {}, std::nullopt, std::nullopt};
  Workspace ws(model);
  LinkPointsAtState state;
  VecX q = VecX::Constant(6, 0.2);
  VecX qd = VecX::Constant(6, 0.4);
  link_points_at(model, ws, plan, payload, ContactType::kTransient, q, qd, state);
  safetymap::testing::AllocationWindow window;
  for (int k = 0; k < 100; ++k) {
    q[k % 6] += 0.01;
    qd[(k + 1) % 6] -= 0.02;
    link_points_at(model, ws, plan, payload, ContactType::kTransient, q, qd, state);
  }
  window.close();
  EXPECT_EQ(window.count(), 0);
  EXPECT_TRUE(state.limiting.has_value());
}

}  // namespace
}  // namespace safetymap::engine
