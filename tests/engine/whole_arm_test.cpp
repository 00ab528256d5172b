// The whole-arm check (issue #26): the links' shapes, their checked points, and each point's
// speed, reflected mass and permitted speed against closed forms and a second algorithm.
#include "engine/whole_arm.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <regex>
#include <sstream>

#include "core/common/error.hpp"
#include "core/dynamics/dynamics.hpp"
#include "core/model/urdf_loader.hpp"
#include "engine/service.hpp"
#include "engine/time_optimal.hpp"
#include "engine/trajectory.hpp"
#include "tests/support/error_of.hpp"
#include "tests/support/random_robot.hpp"

namespace safetymap::engine {
namespace {

// A planar arm in the x-y plane: joint1 at the base, joint2 at the elbow (l1 along x), point
// masses m1 at the elbow and m2 at the end of link 2 (l2 along x of link 2).
std::string planar_arm(double l1, double l2, double m1, double m2) {
  std::ostringstream x;
  x.precision(17);
  x << "<robot name='planar'><link name='base'/>"
    << "<joint name='joint1' type='revolute'><parent link='base'/><child link='link1'/>"
    << "<axis xyz='0 0 1'/><limit lower='-3' upper='3' effort='1' velocity='2'/></joint>"
    << "<link name='link1'><inertial><origin xyz='" << l1 << " 0 0'/><mass value='" << m1
    << "'/><inertia ixx='0' iyy='0' izz='0' ixy='0' ixz='0' iyz='0'/></inertial></link>"
    << "<joint name='joint2' type='revolute'><parent link='link1'/><child link='link2'/>"
    << "<origin xyz='" << l1 << " 0 0'/><axis xyz='0 0 1'/>"
    << "<limit lower='-3' upper='3' effort='1' velocity='2'/></joint>"
    << "<link name='link2'><inertial><origin xyz='" << l2 << " 0 0'/><mass value='" << m2
    << "'/><inertia ixx='0' iyy='0' izz='0' ixy='0' ixz='0' iyz='0'/></inertial></link>"
    << "<joint name='tip_joint' type='fixed'><parent link='link2'/><child link='tip'/>"
    << "<origin xyz='" << l2 << " 0 0'/></joint><link name='tip'/></robot>";
  return x.str();
}

Model planar_model(const LinkOptions& links) {
  UrdfOptions options;
  options.links = links;
  return load_urdf_string(planar_arm(0.5, 0.4, 3.0, 2.0), options);
}

TEST(WholeArm, ElbowReflectedMassAndPermittedSpeedInClosedForm) {
  // The capsule on link1 runs from the shoulder to the elbow (its one child joint's origin).
  LinkOptions links;
  links.capsules.push_back({"link1", 0.0, std::nullopt});
  links.regions["link1"] = {"chest"};
  const Model model = planar_model(links);
  ASSERT_EQ(model.links().shapes.size(), 1u);
  EXPECT_EQ(model.links().shapes[0].segment_body[1], Vec3(0.5, 0.0, 0.0));
  const LinkPointPlan plan = plan_link_points(model, {"hand_fingers"});
  ASSERT_EQ(plan.points.size(), 2u);
  EXPECT_EQ(plan.points[1].name, "capsule0.end1");
  Workspace ws(model);
  LinkPointsAtState state;
  for (const double mp : {0.0, 1.5}) {
    std::optional<Payload> payload;
    if (mp > 0.0) payload = Payload{mp, Vec3::Zero(), Mat3::Zero(), {}, std::nullopt, std::nullopt};
    for (const double q2 : {0.3, 1.1, -2.0}) {
      const VecX q = (VecX(2) << 0.7, q2).finished();
      const VecX qd = (VecX(2) << 1.3, -0.6).finished();
      link_points_at(model, ws, plan, payload, ContactType::kTransient, q, qd, state);
      // The shoulder end does not move: not compared (radius 0: a point, not a centre).
      EXPECT_EQ(state.points[0].speed_mps, 0.0);
      EXPECT_FALSE(state.points[0].mass.has_value());
      EXPECT_FALSE(state.points[0].centre_still);
      const LinkPointSpeed& elbow = state.points[1];
      // Elbow: |v| = l1 |qd1|, along the normal of link 1; mass m1 + (m2 + mp) sin^2 q2.
      EXPECT_NEAR(elbow.speed_mps, 0.5 * 1.3, 1e-12);
      EXPECT_NEAR(elbow.position_m.x(), 0.5 * std::cos(0.7), 1e-12);
      ASSERT_TRUE(elbow.mass.has_value());
      const double mass = 3.0 + (2.0 + mp) * std::sin(q2) * std::sin(q2);
      EXPECT_NEAR(elbow.mass->mass_kg, mass, 1e-9 * mass);
      // Chest: F = 280 N transient, k = 25 N/mm, m_H = 40 kg.
      const double mu = 1.0 / (1.0 / 40.0 + 1.0 / mass);
      const double permitted = 280.0 / std::sqrt(mu * 25000.0);
      ASSERT_TRUE(elbow.permitted_mps.has_value());
      EXPECT_NEAR(*elbow.permitted_mps, permitted, 1e-9 * permitted);
      EXPECT_NEAR(elbow.ratio, 0.65 / permitted, 1e-9);
      EXPECT_EQ(plan.region_sets[static_cast<std::size_t>(plan.region_set[1])][0], "chest");
      EXPECT_EQ(state.limiting, 1);
    }
  }
}

TEST(WholeArm, OffsetPointLeadsAlongTheCentresMotion) {
  LinkOptions links;
  links.capsules.push_back({"link2", 0.1, std::array<Vec3, 2>{Vec3(0.0, 0, 0), Vec3(0.4, 0, 0)}});
  const Model model = planar_model(links);
  const LinkPointPlan plan = plan_link_points(model, {"chest"});
  Workspace ws(model);
  LinkPointsAtState state;
  const VecX q = VecX::Zero(2);
  const VecX qd =
      (VecX(2) << 0.0, 1.0)
          .finished();  // link 2 turns about the elbow at (0.5, 0): its ends move along +y
  link_points_at(model, ws, plan, std::nullopt, ContactType::kTransient, q, qd, state);
  // end0 sits on the elbow's axis: its centre does not move, so it is not compared.
  EXPECT_TRUE(state.points[0].centre_still);
  EXPECT_EQ(state.centres_still, 1);
  EXPECT_FALSE(state.points[0].mass.has_value());
  EXPECT_EQ(state.points[0].position_m, Vec3(0.5, 0.0, 0.0));
  EXPECT_NEAR((state.points[1].position_m - Vec3(0.9, 0.1, 0.0)).norm(), 0.0, 1e-12);
  // The offset point at (0.9, 0.1) turns about (0.5, 0): speed sqrt(0.4^2 + 0.1^2).
  EXPECT_NEAR(state.points[1].speed_mps, std::sqrt(0.17), 1e-12);
}

// Adds a random <collision> primitive to some links of a random chain's URDF.
std::string with_collisions(std::string urdf, testing::RandomRobotGenerator& gen) {
  const std::regex link_open("<link name='([a-z_0-9]+)'>");
  std::string out;
  auto begin = std::sregex_iterator(urdf.begin(), urdf.end(), link_open);
  std::size_t last = 0;
  int kind = 0;
  for (auto it = begin; it != std::sregex_iterator(); ++it) {
    const std::smatch& m = *it;
    out += urdf.substr(last, static_cast<std::size_t>(m.position(0)) - last) + m.str(0);
    last = static_cast<std::size_t>(m.position(0) + m.length(0));
    std::ostringstream c;
    c.precision(17);
    c << "<collision><origin xyz='" << gen.uniform(-0.1, 0.1) << " " << gen.uniform(-0.1, 0.1)
      << " " << gen.uniform(-0.1, 0.1) << "' rpy='" << gen.uniform(-3, 3) << " "
      << gen.uniform(-1.5, 1.5) << " " << gen.uniform(-3, 3) << "'/><geometry>";
    switch (kind++ % 3) {
      case 0:
        c << "<box size='" << gen.uniform(0.02, 0.2) << " " << gen.uniform(0.02, 0.2) << " "
          << gen.uniform(0.02, 0.2) << "'/>";
        break;
      case 1:
        c << "<cylinder radius='" << gen.uniform(0.02, 0.1) << "' length='"
          << gen.uniform(0.05, 0.3) << "'/>";
        break;
      default:
        c << "<sphere radius='" << gen.uniform(0.02, 0.1) << "'/>";
    }
    c << "</geometry></collision>";
    out += c.str();
  }
  return out + urdf.substr(last);
}

TEST(WholeArm, EveryCheckedPointAgreesWithTheTruncatedChainOnRandomChains) {
  testing::RandomRobotGenerator gen(2026);
  int compared = 0;
  for (int trial = 0; trial < 12; ++trial) {
    testing::RandomRobotOptions robot_options;
    robot_options.dof = 2 + trial % 6;
    const testing::RandomRobot robot = gen.make(robot_options);
    UrdfOptions options;
    options.tip_link = robot.tip_link;
    options.links.capsules.push_back(
        {"link1", gen.uniform(0.01, 0.1),
         std::array<Vec3, 2>{Vec3(gen.uniform(-0.1, 0.1), 0.0, 0.0), Vec3(0.0, 0.2, 0.1)}});
    const Model model = load_urdf_string(with_collisions(robot.urdf, gen), options);
    ASSERT_GT(model.links().shapes.size(), 1u);
    const LinkPointPlan plan = plan_link_points(model, {"chest"});
    const std::optional<Payload> payload =
        trial % 2 ? std::optional<Payload>(Payload{1.7,
                                                   Vec3(0.02, -0.05, 0.1),
                                                   Mat3(Vec3(0.01, 0.02, 0.015).asDiagonal()),
                                                   {},
                                                   std::nullopt,
                                                   std::nullopt})
                  : std::nullopt;
    const Model with_payload = payload ? attach_payload(model, *payload) : model;
    Workspace ws(model);
    Workspace ws_payload(with_payload);
    LinkPointsAtState state;
    const int n = model.dof();
    for (int sample = 0; sample < 3; ++sample) {
      VecX q(n), qd(n);
      for (int i = 0; i < n; ++i) {
        const Dof& d = model.dof_at(i);
        q[i] = gen.uniform(std::max(d.lower, -3.0), std::min(d.upper, 3.0));
        qd[i] = gen.uniform(-1.0, 1.0);
      }
      link_points_at(model, ws, plan, payload, ContactType::kTransient, q, qd, state);
      forward_kinematics(with_payload, ws_payload, q);
      mass_matrix(with_payload, ws_payload);
      const MatX M_inverse = ws_payload.M.inverse();
      for (std::size_t k = 0; k < plan.points.size(); ++k) {
        const LinkCheckedPoint& point = plan.points[k];
        const LinkPointSpeed& got = state.points[k];
        // The chain truncated at the point's body, with the point as its tip.
        const auto jacobian_at = [&](const Vec3& p_W) {
          const int b = point.body;
          std::vector<Dof> dofs(model.dofs().begin(), model.dofs().begin() + b + 1);
          const Pose& X_WB = ws.X_WB[static_cast<std::size_t>(b)];
          Pose X_last_tip;
          X_last_tip.p = X_WB.R.transpose() * (p_W - X_WB.p);
          const Model truncated("truncated", "base", "point", std::move(dofs), X_last_tip);
          Workspace tws(truncated);
          forward_kinematics(truncated, tws, q.head(b + 1));
          tip_jacobian(truncated, tws);
          EXPECT_NEAR((tws.X_WE.p - p_W).norm(), 0.0, 1e-12);
          MatX J_v = MatX::Zero(3, n);
          J_v.leftCols(b + 1) = tws.J_WE.topRows<3>();
          return J_v;
        };
        const Vec3 centre = ws.X_WB[static_cast<std::size_t>(point.body)].apply(point.p_B);
        Vec3 p_W = centre;
        if (point.offset_m > 0.0) {
          const Vec3 v_c = jacobian_at(centre) * qd;
          p_W = centre + point.offset_m * v_c / v_c.norm();
        }
        EXPECT_NEAR((got.position_m - p_W).norm(), 0.0, 1e-9) << point.name;
        const MatX J_v = jacobian_at(p_W);
        const Vec3 v = J_v * qd;
        EXPECT_NEAR(got.speed_mps, v.norm(), 1e-9 * std::max(1.0, v.norm())) << point.name;
        ASSERT_TRUE(got.mass.has_value()) << point.name;
        const Vec3 u = v.normalized();
        const double mass = 1.0 / (u.transpose() * J_v * M_inverse * J_v.transpose() * u)(0, 0);
        EXPECT_NEAR(got.mass->mass_kg, mass, 1e-9 * mass) << point.name;
        const double permitted =
            point_safe_velocity(mass, "chest", ContactType::kTransient, std::nullopt).v_max_m_per_s;
        EXPECT_NEAR(*got.permitted_mps, permitted, 1e-9 * permitted) << point.name;
        ++compared;
      }
    }
  }
  EXPECT_GT(compared, 300);
}

TEST(WholeArm, PublicIiwaUrdfShapes) {
  // tests/fixtures/README.md cites the source: cylinders on links 0 to 5, meshes on 6 and 7.
  const Model model = load_urdf_file(std::string(SAFETYMAP_SOURCE_DIR) +
                                     "/tests/fixtures/iiwa14_primitive_collision.urdf");
  const std::vector<LinkShape>& shapes = model.links().shapes;
  // Link 0 is fixed to the base: it cannot move, so its cylinder is not a checked shape.
  ASSERT_EQ(shapes.size(), 5u);
  const double radius[5] = {0.101, 0.101, 0.092, 0.092, 0.07};
  const double length[5] = {0.29, 0.29, 0.29, 0.25, 0.29};
  for (int i = 0; i < 5; ++i) {
    const LinkShape& s = shapes[static_cast<std::size_t>(i)];
    EXPECT_EQ(s.link, "iiwa_link_" + std::to_string(i + 1));
    EXPECT_EQ(s.name, "cylinder0");
    EXPECT_EQ(s.kind, LinkShapeKind::kCylinder);
    EXPECT_EQ(s.source, LinkShapeSource::kUrdfCollision);
    EXPECT_EQ(s.body, i);
    EXPECT_EQ(s.radius_m, radius[i]);
    EXPECT_EQ(s.length_m, length[i]);
  }
  EXPECT_EQ(shapes[1].X_link_shape.p, Vec3(0.0, 0.056, 0.035));
  // rpy = (pi/2, 0, 0) turns the cylinder's z axis onto the link's -y axis.
  EXPECT_NEAR((shapes[1].X_link_shape.R * Vec3::UnitZ() - Vec3(0.0, -1.0, 0.0)).norm(), 0.0, 1e-15);
  const std::vector<LinkCheckedPoint> points = link_checked_points(shapes);
  EXPECT_EQ(points.size(), 5u * 2u * kCylinderRimPoints);
  EXPECT_EQ(points[17].name, "cylinder0.rim1_p1");
  // A rim point sits at radius r from the axis and half the length along it.
  const LinkCheckedPoint& rim = points[40];  // link 2, rim0_p8
  const Vec3 local = shapes[1].X_body_shape.R.transpose() * (rim.p_B - shapes[1].X_body_shape.p);
  EXPECT_NEAR(local.head<2>().norm(), 0.101, 1e-15);
  EXPECT_NEAR(local.z(), -0.145, 1e-15);
  // The meshes of links 6 and 7 were not read (no hull given): named, and the whole arm refused.
  const std::string unread =
      "link 'iiwa_link_6': collision 0 mesh 'meshes/collision/link_6.obj' is not read: no hull "
      "of it was sent with the robot";
  bool warned = false;
  for (const std::string& w : model.warnings()) warned = warned || w.find(unread) == 0;
  EXPECT_TRUE(warned);
  ASSERT_EQ(model.links().unread_meshes.size(), 2u);
  EXPECT_EQ(model.links().unread_meshes[1].link, "iiwa_link_7");
  try {
    plan_link_points(model, {"chest"});
    ADD_FAILURE() << "the whole arm was not refused";
  } catch (const NotApplicable& e) {
    EXPECT_EQ(std::string(e.what()), unread_mesh_message(model.links().unread_meshes[0]));
  }
}

Model iiwa_with_capsule(bool shapes) {
  UrdfOptions options;
  if (shapes) {
    options.links.capsules.push_back(
        {"iiwa_link_6", 0.06, std::array<Vec3, 2>{Vec3::Zero(), Vec3(0.0, 0.081, 0.0)}});
    options.links.capsules.push_back({"iiwa_link_7", 0.05, std::nullopt});  // its mesh unread
    options.links.regions["iiwa_link_2"] = {"upper_arm_elbow"};
  }
  const std::string path =
      std::string(SAFETYMAP_SOURCE_DIR) + "/tests/fixtures/iiwa14_primitive_collision.urdf";
  if (shapes) return load_urdf_file(path, options);
  // The same arm without shapes: its collision elements removed.
  std::ifstream file(path);
  std::stringstream text;
  text << file.rdbuf();
  std::string bare = text.str();
  const std::size_t robot = bare.find("<robot");  // the comment above it names the element
  for (std::size_t at = bare.find("<collision>", robot); at != std::string::npos;
       at = bare.find("<collision>", robot)) {
    const std::string end = "</collision>";
    bare.erase(at, bare.find(end, at) + end.size() - at);
  }
  return load_urdf_string(bare, options);
}

TrajectoryRequest iiwa_path() {
  TrajectoryRequest r;
  const double qs[3][7] = {{0.0, 0.3, 0.0, -0.8, 0.0, 0.5, 0.0},
                           {0.6, 0.6, 0.3, -1.1, 0.4, 0.2, 0.5},
                           {1.2, 0.9, 0.5, -1.4, 0.8, -0.2, 1.0}};
  for (int k = 0; k < 3; ++k) {
    r.waypoints.push_back({0.5 * k, Eigen::Map<const VecX>(qs[k], 7), std::nullopt});
  }
  r.payload = Payload{2.0, Vec3(0, 0, 0.05), Mat3::Zero(), {}, std::nullopt, std::nullopt};
  r.iso = IsoOptions{{"chest"}, ContactType::kTransient};
  r.resolution = 3;
  return r;
}

TEST(WholeArm, TrajectoryCheckAndSpeedLimitCompareEveryLinkPoint) {
  const Model model = iiwa_with_capsule(true);
  const TrajectoryRequest request = iiwa_path();
  Workspace ws(model);
  const TrajectoryCheck check = check_trajectory(model, ws, request);
  const SpeedLimitPlan plan = plan_speed_limit(model, request);
  ASSERT_EQ(check.point_names.size(), 1u + 5u * 32u + 4u);
  EXPECT_EQ(check.point_names[1], "iiwa_link_1:cylinder0.rim0_p0");
  EXPECT_EQ(check.point_names.back(), "iiwa_link_7:capsule0.end1");
  EXPECT_EQ(check.regions[33], std::vector<std::string>{"upper_arm_elbow"});  // iiwa_link_2
  const LinkPointPlan links = plan_link_points(model, request.iso.regions);
  LinkPointsAtState alone;
  StateSpeedLimit state;
  double largest_link_ratio = 0.0;
  for (const TrajectorySample& sample : check.samples) {
    speed_limit_at(model, ws, request, plan, sample.q, sample.qd, state);
    link_points_at(model, ws, links, request.payload, ContactType::kTransient, sample.q, sample.qd,
                   alone);
    ASSERT_EQ(state.sample.points.size(), sample.points.size());
    for (std::size_t p = 0; p < sample.points.size(); ++p) {
      EXPECT_EQ(state.sample.points[p].ratio, sample.points[p].ratio) << check.point_names[p];
    }
    for (std::size_t k = 0; k < alone.points.size(); ++k) {
      const PointSpeed& got = sample.points[1 + k];
      EXPECT_EQ(got.speed_mps, alone.points[k].speed_mps);
      // The check's dynamics carry the payload in the tip body (attach_payload), link_points_at
      // adds it as J^T C J: the same masses up to rounding.
      EXPECT_NEAR(got.ratio, alone.points[k].ratio, 1e-12 * alone.points[k].ratio);
      largest_link_ratio = std::max(largest_link_ratio, got.ratio);
    }
  }
  EXPECT_GT(largest_link_ratio, 0.0);
  EXPECT_GE(check.max_ratio, largest_link_ratio);
  EXPECT_GE(check.verified_max_ratio, check.max_ratio);
  // A retimed trajectory slows down for the links too: every checked ratio ends at or below 1.
  const std::optional<RetimedTrajectory> retimed = retime_trajectory(model, ws, request, check);
  ASSERT_TRUE(retimed.has_value());
  EXPECT_TRUE(retimed->converged);
  EXPECT_LE(retimed->max_ratio, 1.0);
}

TEST(WholeArm, TimeOptimalTimingCoversTheWholeArm) {
  TimeOptimalRequest request;
  request.path = iiwa_path();
  request.acceleration_limits = VecX::Constant(7, 8.0);
  request.grid_points = 200;
  double durations[2] = {0.0, 0.0};
  for (const bool shapes : {false, true}) {
    const Model model = iiwa_with_capsule(shapes);
    Workspace ws(model);
    const TimeOptimalTrajectory t = time_optimal_trajectory(model, ws, request);
    EXPECT_TRUE(t.converged);
    EXPECT_LE(t.verified_max_ratio, 1.0 + kVerificationTolerance);
    EXPECT_EQ(t.point_names.size(), shapes ? 1u + 5u * 32u + 4u : 1u);
    durations[shapes ? 1 : 0] = t.duration_s;
  }
  // The links' points only add bounds: the whole arm is never faster than the tip alone.
  EXPECT_GE(durations[1], durations[0]);
}

TEST(WholeArm, LinkOptionsAreStoredBesideTheOverridesAndKeepOldContentHashes) {
  std::map<std::string, JointOverride> overrides;
  overrides["joint2"].velocity_limit = 1.5;
  // Without link options the stored bytes are the overrides' own: old robots keep their hash.
  EXPECT_EQ(Service::robot_options_json(overrides, {}), Service::overrides_json(overrides));
  EXPECT_EQ(Service::robot_options_json({}, {}), "{}");
  LinkOptions links;
  links.capsules.push_back({"link1", 0.05, std::nullopt});
  links.capsules.push_back(
      {"link2", 0.1, std::array<Vec3, 2>{Vec3(0.1, 0.2, 0.3), Vec3(-0.4, 0.5, 1.0 / 3.0)}});
  links.regions["link2"] = {"chest", "abdomen"};
  const std::string text = Service::robot_options_json(overrides, links);
  EXPECT_EQ(
      text.substr(0, text.find("\"@links\"")),
      Service::overrides_json(overrides).substr(0, Service::overrides_json(overrides).size() - 1) +
          ",");
  const LinkOptions back = Service::parse_link_options_json(text);
  ASSERT_EQ(back.capsules.size(), 2u);
  EXPECT_EQ(back.capsules[0].link, "link1");
  EXPECT_FALSE(back.capsules[0].segment.has_value());
  EXPECT_EQ((*back.capsules[1].segment)[1].z(), 1.0 / 3.0);  // 17 digits: exact
  EXPECT_EQ(back.regions, links.regions);
  EXPECT_EQ(Service::parse_overrides_json(text).size(), 1u);
  EXPECT_EQ(Service::robot_options_json(Service::parse_overrides_json(text), back), text);
  std::map<std::string, JointOverride> reserved;
  reserved["@links"].armature = 0.1;
  EXPECT_EQ(testing::error_of([&] { Service::robot_options_json(reserved, links); }),
            "joint '@links': the name is reserved for the link options; rename the joint");
}

TEST(WholeArm, BadInputNamesTheLinkAndTheField) {
  const auto error_with = [](const LinkOptions& links) {
    UrdfOptions options;
    options.links = links;
    return testing::error_of([&] { load_urdf_string(planar_arm(0.5, 0.4, 3.0, 2.0), options); });
  };
  LinkOptions unknown;
  unknown.capsules.push_back({"elbow", 0.05, std::nullopt});
  EXPECT_EQ(error_with(unknown),
            "link_capsules[0]: link 'elbow': the URDF has no such link; links that move: "
            "'link1', 'link2', 'tip'");
  LinkOptions negative;
  negative.capsules.push_back({"link1", -0.05, std::nullopt});
  EXPECT_EQ(error_with(negative),
            "link_capsules[0]: link 'link1': radius = -0.05 must be finite, non-negative and at "
            "most 1e+03 m");
  LinkOptions still;
  still.capsules.push_back({"base", 0.05, std::nullopt});
  EXPECT_EQ(error_with(still),
            "link_capsules[0]: link 'base' does not move (it is fixed to the base 'base' before "
            "the first movable joint, or not below it), so it cannot touch anyone through the "
            "arm's motion; links that move: 'link1', 'link2', 'tip'");
  LinkOptions no_child;
  no_child.capsules.push_back({"tip", 0.05, std::nullopt});
  EXPECT_EQ(error_with(no_child),
            "link_capsules[0]: link 'tip': the segment is required: the link has no child joint, "
            "so its default (link origin to its one child joint's origin) does not exist; give "
            "LINK=RADIUS,x1,y1,z1,x2,y2,z2 in the link's frame");
  LinkOptions region_still;
  region_still.regions["base"] = {"chest"};
  EXPECT_NE(error_with(region_still).find("link_regions['base']: link 'base' does not move"),
            std::string::npos);

  LinkOptions links;
  links.capsules.push_back({"link1", 0.05, std::nullopt});
  links.regions["link1"] = {"elbow"};
  const Model model = planar_model(links);
  EXPECT_EQ(testing::error_of([&] { plan_link_points(model, {"chest"}); }).substr(0, 70),
            "link_regions['link1'] (the robot's): region: unknown body region 'elbo");
  LinkOptions bare;
  bare.capsules.push_back({"link2", 0.05, std::nullopt});
  const Model no_regions = planar_model(bare);
  EXPECT_EQ(testing::error_of([&] { plan_link_points(no_regions, {}); }),
            "link 'link2' has no body region: give the request's default regions or the link's "
            "own (--link-region link2=REGION)");
  EXPECT_EQ(testing::error_of([&] {
              plan_link_points(no_regions, {"chest"}, {{"link1", {"chest"}}});
            }),
            "link_regions['link1']: link 'link1' has no shape of the robot; links with shapes: "
            "'link2'");
}

TEST(WholeArm, TheNumberOfShapesIsBounded) {
  LinkOptions links;
  for (int i = 0; i <= kMaxLinkShapes; ++i) links.capsules.push_back({"link1", 0.01, std::nullopt});
  UrdfOptions options;
  options.links = links;
  EXPECT_EQ(testing::error_of([&] { load_urdf_string(planar_arm(0.5, 0.4, 3.0, 2.0), options); }),
            "link 'link1': more than 256 shapes on the links of the chain (collision primitives "
            "and capsules), the limit kMaxLinkShapes");
}

}  // namespace
}  // namespace safetymap::engine
