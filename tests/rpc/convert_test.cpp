// The wire layer's reply converters in process: every field of a map cell, a payload cell and a
// region's safe velocity reaches its proto field unchanged, and a RegisterRobot request becomes
// the engine's robot spec (with the overrides' errors naming the joint).
#include "rpc/convert.hpp"

#include <gtest/gtest.h>

#include "core/common/error.hpp"

namespace safetymap::rpc {
namespace {

Stats stats(double base) {
  return {base, base + 0.1, base + 0.2, base + 0.3, base + 0.4};
}

void expect_stats(const pb::Stats& got, double base) {
  EXPECT_EQ(got.min(), base);
  EXPECT_EQ(got.p05(), base + 0.1);
  EXPECT_EQ(got.median(), base + 0.2);
  EXPECT_EQ(got.p95(), base + 0.3);
  EXPECT_EQ(got.max(), base + 0.4);
}

TEST(Convert, CuboidDirectionCellAndSeries) {
  SafetyMap map;
  map.params.directions = {Vec3::UnitX(), Vec3::UnitY()};
  map.reflected_mass_kg = {1.0, 2.0, 3.0, 4.0, 5.0, 6.0};  // 3 samples x 2 directions
  map.omega_free_mps = {0.1, 0.2, 0.3, 0.4, 0.5, 0.6};
  Cuboid cuboid;
  cuboid.index = {1, -2, 3};
  cuboid.bounds = Eigen::AlignedBox3d(Vec3(0.1, -0.4, 0.6), Vec3(0.3, -0.2, 0.8));
  cuboid.samples = {2, 0};

  pb::Cuboid out;
  to_proto(cuboid, 7, &out);
  EXPECT_EQ(out.cuboid_id(), 7);
  EXPECT_EQ(out.index_x(), 1);
  EXPECT_EQ(out.index_y(), -2);
  EXPECT_EQ(out.index_z(), 3);
  EXPECT_EQ(out.min_m().y(), -0.4);
  EXPECT_EQ(out.max_m().z(), 0.8);
  EXPECT_EQ(out.sample_count(), 2);
  EXPECT_EQ(out.directions_size(), 0);

  const DirectionSummary summary{42, stats(1.0), stats(2.0), stats(3.0)};
  pb::DirectionCell cell;
  to_proto(summary, 1, &cell);
  EXPECT_EQ(cell.direction(), 1);
  EXPECT_EQ(cell.count(), 42);
  expect_stats(cell.reflected_mass_kg(), 1.0);
  expect_stats(cell.omega_zero_mps(), 2.0);
  expect_stats(cell.omega_free_mps(), 3.0);
  EXPECT_EQ(cell.sample_reflected_mass_kg_size(), 0);

  // Sample k, direction d at k * D + d, in the cuboid's sample order.
  add_sample_series(map, cuboid, 1, &cell);
  ASSERT_EQ(cell.sample_reflected_mass_kg_size(), 2);
  EXPECT_EQ(cell.sample_reflected_mass_kg(0), 6.0);
  EXPECT_EQ(cell.sample_reflected_mass_kg(1), 2.0);
  ASSERT_EQ(cell.sample_omega_free_mps_size(), 2);
  EXPECT_EQ(cell.sample_omega_free_mps(0), 0.6);
  EXPECT_EQ(cell.sample_omega_free_mps(1), 0.2);
}

TEST(Convert, PayloadCellCarriesEveryFigure) {
  PayloadCell cell;
  cell.cuboid = 3;
  cell.direction = 2;
  cell.count = 17;
  PointSummary tip;
  tip.name = "tip";
  tip.reflected_mass_kg = stats(1.0);
  tip.has_velocities = true;
  tip.omega_zero_mps = stats(2.0);
  tip.omega_free_mps = stats(3.0);
  tip.lever_arm_mps = stats(4.0);
  RegionSummary hand;
  hand.region = "hand";
  hand.fraction_faster = 0.25;
  hand.safe_velocity_mps = stats(5.0);
  hand.allowed_velocity_mps = stats(6.0);
  hand.refined = true;
  hand.robot_velocity_max_mps = 1.5;
  hand.robot_may_be_faster = true;
  tip.regions = {hand};
  tip.sample_mass_kg = {1.25, 2.5};
  tip.sample_velocity_mps = {0.75};
  PointSummary probe;
  probe.name = "probe";
  probe.reflected_mass_kg = stats(7.0);
  probe.omega_free_mps = stats(8.0);  // not sent: no velocities
  cell.points = {tip, probe};

  pb::PayloadCell out;
  to_proto(cell, &out);
  EXPECT_EQ(out.cuboid_id(), 3);
  EXPECT_EQ(out.direction(), 2);
  EXPECT_EQ(out.count(), 17);
  ASSERT_EQ(out.points_size(), 2);
  const pb::PointFigures& t = out.points(0);
  EXPECT_EQ(t.name(), "tip");
  expect_stats(t.reflected_mass_kg(), 1.0);
  EXPECT_TRUE(t.has_velocities());
  expect_stats(t.omega_zero_mps(), 2.0);
  expect_stats(t.omega_free_mps(), 3.0);
  expect_stats(t.lever_arm_mps(), 4.0);
  ASSERT_EQ(t.regions_size(), 1);
  EXPECT_EQ(t.regions(0).region(), "hand");
  EXPECT_EQ(t.regions(0).fraction_faster(), 0.25);
  expect_stats(t.regions(0).safe_velocity_mps(), 5.0);
  expect_stats(t.regions(0).allowed_velocity_mps(), 6.0);
  EXPECT_TRUE(t.regions(0).refined());
  EXPECT_EQ(t.regions(0).robot_velocity_max_mps(), 1.5);
  EXPECT_TRUE(t.regions(0).robot_may_be_faster());
  ASSERT_EQ(t.sample_mass_kg_size(), 2);
  EXPECT_EQ(t.sample_mass_kg(1), 2.5);
  ASSERT_EQ(t.sample_velocity_mps_size(), 1);
  EXPECT_EQ(t.sample_velocity_mps(0), 0.75);
  const pb::PointFigures& p = out.points(1);
  EXPECT_EQ(p.name(), "probe");
  expect_stats(p.reflected_mass_kg(), 7.0);
  EXPECT_FALSE(p.has_velocities());
  EXPECT_FALSE(p.has_omega_free_mps());
}

TEST(Convert, SafeVelocityAllowsTheSmallerAndSaysWhenTheRobotIsFaster) {
  SafeVelocity safe;
  safe.permitted = true;
  safe.v_max_m_per_s = 0.5;
  safe.reduced_mass_kg = 1.75;
  safe.force_limit_n = 280.0;
  safe.energy_limit_j = 0.49;
  safe.note = "";
  pb::SafeVelocity slower, faster;
  to_proto("hand", safe, 0.25, &slower);
  to_proto("hand", safe, 0.75, &faster);
  EXPECT_EQ(slower.region(), "hand");
  EXPECT_TRUE(slower.permitted());
  EXPECT_EQ(slower.v_max_mps(), 0.5);
  EXPECT_EQ(slower.reduced_mass_kg(), 1.75);
  EXPECT_EQ(slower.force_limit_n(), 280.0);
  EXPECT_EQ(slower.energy_limit_j(), 0.49);
  EXPECT_EQ(slower.allowed_velocity_mps(), 0.25);
  EXPECT_FALSE(slower.robot_faster());
  EXPECT_EQ(faster.allowed_velocity_mps(), 0.5);
  EXPECT_TRUE(faster.robot_faster());

  SafeVelocity refused;
  refused.permitted = false;
  refused.note = "no contact permitted";
  pb::SafeVelocity out;
  to_proto("skull_and_forehead", refused, 0.1, &out);
  EXPECT_FALSE(out.permitted());
  EXPECT_EQ(out.allowed_velocity_mps(), 0.0);
  EXPECT_TRUE(out.robot_faster());
  EXPECT_EQ(out.note(), "no contact permitted");
}

TEST(Convert, RegisterRobotRequestBecomesTheRobotSpec) {
  pb::RegisterRobotRequest request;
  request.set_name("arm");
  request.set_urdf("<robot name='arm'/>");
  request.set_base_link("base");
  request.set_tip_link("flange");
  pb::JointOverride* o = request.add_overrides();
  o->set_joint("j1");
  o->set_armature_kgm2(0.25);
  const engine::RobotSpec spec = from_proto(request);
  EXPECT_EQ(spec.name, "arm");
  EXPECT_EQ(spec.urdf, "<robot name='arm'/>");
  EXPECT_EQ(spec.base_link, "base");
  EXPECT_EQ(spec.tip_link, "flange");
  ASSERT_EQ(spec.overrides.count("j1"), 1u);
  EXPECT_EQ(spec.overrides.at("j1").armature, 0.25);
  EXPECT_FALSE(spec.overrides.at("j1").velocity_limit.has_value());

  request.add_overrides()->set_joint("j1");
  try {
    from_proto(request);
    ADD_FAILURE() << "a joint given twice was accepted";
  } catch (const InvalidInput& e) {
    EXPECT_STREQ(e.what(), "overrides: joint 'j1' given twice");
  }
}

// A payload's shape, its contacts and the points' contacts survive the wire: sizes, centres and
// hull points exactly; a box's rotation through URDF rpy to 1e-15 (identity exactly).
TEST(Convert, PayloadShapeAndContactsRoundTrip) {
  Payload payload;
  payload.mass_kg = 2.0;
  payload.shape = PayloadShape{BoxShape{Vec3(0.01, 0.02, 0.08), Vec3(0.04, 0.03, 0.06),
                                        rotation_from_rpy(Vec3(0.1, -0.2, 0.3))}};
  payload.leading_contact = PressureContact{"sternum", 0.5};
  pb::Payload wire;
  to_proto(payload, &wire);
  EXPECT_NEAR(wire.shape().box().rpy_rad().x(), 0.1, 1e-15);
  EXPECT_NEAR(wire.shape().box().rpy_rad().y(), -0.2, 1e-15);
  EXPECT_NEAR(wire.shape().box().rpy_rad().z(), 0.3, 1e-15);
  EXPECT_EQ(wire.leading_contact().location(), "sternum");
  EXPECT_EQ(wire.leading_contact().area_cm2(), 0.5);
  Payload back = from_proto(wire);
  const auto& box = std::get<BoxShape>(back.shape->geometry);
  EXPECT_EQ(box.centre_m, Vec3(0.01, 0.02, 0.08));
  EXPECT_EQ(box.half_extents_m, Vec3(0.04, 0.03, 0.06));
  EXPECT_LT((box.R_EB - std::get<BoxShape>(payload.shape->geometry).R_EB).cwiseAbs().maxCoeff(),
            1e-15);
  ASSERT_TRUE(back.leading_contact.has_value());
  EXPECT_EQ(back.leading_contact->location, "sternum");

  payload.shape = PayloadShape{BoxShape{Vec3::Zero(), Vec3(0.1, 0.1, 0.1), Mat3::Identity()}};
  to_proto(payload, &wire);
  EXPECT_EQ(std::get<BoxShape>(from_proto(wire).shape->geometry).R_EB, Mat3::Identity());

  payload.shape = PayloadShape{CylinderShape{Vec3(0, 0, 0.1), Vec3(0, 1, 1), 0.02, 0.05}};
  wire.Clear();
  to_proto(payload, &wire);
  const auto cylinder = std::get<CylinderShape>(from_proto(wire).shape->geometry);
  EXPECT_EQ(cylinder.axis, Vec3(0, 1, 1));
  EXPECT_EQ(cylinder.radius_m, 0.02);
  EXPECT_EQ(cylinder.half_length_m, 0.05);
  wire.mutable_shape()->mutable_cylinder()->clear_axis();  // unset axis: the tip's z axis
  EXPECT_EQ(std::get<CylinderShape>(from_proto(wire).shape->geometry).axis, Vec3::UnitZ());

  payload.shape = PayloadShape{SphereShape{Vec3(0, 0, 0.1), 0.03}};
  wire.Clear();
  to_proto(payload, &wire);
  EXPECT_EQ(std::get<SphereShape>(from_proto(wire).shape->geometry).radius_m, 0.03);

  payload.shape = PayloadShape{HullShape{{Vec3(0, 0, 0), Vec3(0.1, 0, 0.2), Vec3(0, 0.1, 0.3)}}};
  wire.Clear();
  to_proto(payload, &wire);
  EXPECT_EQ(std::get<HullShape>(from_proto(wire).shape->geometry).points_m,
            std::get<HullShape>(payload.shape->geometry).points_m);

  const std::vector<PointOfInterest> points = {
      {"edge", Vec3(0, 0, 0.1), PressureContact{"palm_dominant", 1.5}},
      {"plain", Vec3(0.1, 0, 0), std::nullopt}};
  google::protobuf::RepeatedPtrField<pb::PointOfInterest> wire_points;
  to_proto(points, &wire_points);
  const std::vector<PointOfInterest> points_back = from_proto(wire_points);
  ASSERT_EQ(points_back.size(), 2u);
  EXPECT_EQ(points_back[0].contact->location, "palm_dominant");
  EXPECT_EQ(points_back[0].contact->contact_area_cm2, 1.5);
  EXPECT_FALSE(points_back[1].contact.has_value());
}

TEST(Convert, ShapeErrorsNameTheField) {
  pb::Payload wire;
  wire.mutable_shape();
  EXPECT_THROW(
      {
        try {
          from_proto(wire);
        } catch (const InvalidInput& e) {
          EXPECT_STREQ(e.what(),
                       "payload.shape is set but gives no geometry; set one of box, cylinder, "
                       "sphere or hull");
          throw;
        }
      },
      InvalidInput);
  for (int i = 0; i < 1025; ++i) wire.mutable_shape()->mutable_hull()->add_points_m();
  EXPECT_THROW(
      {
        try {
          from_proto(wire);
        } catch (const InvalidInput& e) {
          EXPECT_STREQ(e.what(), "payload.shape.hull.points_m has 1025 points; at most 1024");
          throw;
        }
      },
      InvalidInput);
}

}  // namespace
}  // namespace safetymap::rpc
