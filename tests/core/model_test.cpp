// URDF loading: chain selection, merging, overrides and every validation error with its message.
#include <cmath>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "core/common/error.hpp"
#include "core/model/urdf_loader.hpp"

namespace safetymap {
namespace {

using ::testing::HasSubstr;

// A 2-joint arm with a fixed flange; pieces can be replaced to inject faults.
struct ArmText {
  std::string link1_inertial =
      "<inertial><mass value='2'/><inertia ixx='0.1' ixy='0' ixz='0' iyy='0.1' iyz='0' "
      "izz='0.1'/></inertial>";
  std::string joint1_type = "revolute";
  std::string joint1_origin = "<origin xyz='0 0 0.1' rpy='0 0 0'/>";
  std::string joint1_axis = "<axis xyz='0 0 1'/>";
  std::string joint1_limit = "<limit lower='-2' upper='2' effort='10' velocity='1.5'/>";
  std::string extra;

  std::string str() const {
    return "<robot name='arm'><link name='base'/>"
           "<link name='link1'>" +
           link1_inertial +
           "</link>"
           "<joint name='joint1' type='" +
           joint1_type +
           "'><parent link='base'/><child "
           "link='link1'/>" +
           joint1_origin + joint1_axis + joint1_limit +
           "</joint>"
           "<link name='link2'><inertial><mass value='1'/><inertia ixx='0.01' ixy='0' ixz='0' "
           "iyy='0.01' iyz='0' izz='0.01'/></inertial></link>"
           "<joint name='joint2' type='prismatic'><parent link='link1'/><child link='link2'/>"
           "<origin xyz='0.3 0 0'/><axis xyz='1 0 0'/><limit lower='0' upper='0.5' effort='10' "
           "velocity='0.5'/></joint>"
           "<link name='flange'/><joint name='flange_joint' type='fixed'><parent link='link2'/>"
           "<child link='flange'/><origin xyz='0 0 0.05'/></joint>" +
           extra + "</robot>";
  }
};

std::string load_error(const std::string& urdf, const UrdfOptions& options = {}) {
  try {
    load_urdf_string(urdf, options);
  } catch (const InvalidInput& e) {
    return e.what();
  }
  return "no error";
}

TEST(UrdfLoader, LoadsChainWithDefaults) {
  const Model model = load_urdf_string(ArmText{}.str());
  EXPECT_EQ(model.name(), "arm");
  EXPECT_EQ(model.base_link(), "base");
  EXPECT_EQ(model.tip_link(), "flange");
  ASSERT_EQ(model.dof(), 2);
  EXPECT_EQ(model.joint_names(), (std::vector<std::string>{"joint1", "joint2"}));
  EXPECT_EQ(model.dof_at(1).type, JointType::kPrismatic);
  EXPECT_DOUBLE_EQ(model.velocity_limits()[0], 1.5);
  EXPECT_DOUBLE_EQ(model.upper_limits()[1], 0.5);
  EXPECT_NEAR(model.X_last_tip().p.z(), 0.05, 1e-16);
  EXPECT_TRUE(model.warnings().empty());
}

TEST(UrdfLoader, ChoosesBaseAndTip) {
  UrdfOptions options;
  options.base_link = "link1";
  options.tip_link = "link2";
  const Model model = load_urdf_string(ArmText{}.str(), options);
  ASSERT_EQ(model.dof(), 1);
  EXPECT_EQ(model.dof_at(0).joint_name, "joint2");
}

TEST(UrdfLoader, OffPathBodiesAreMergedIntoTheirParent) {
  ArmText arm;
  arm.extra =
      "<link name='camera'><inertial><origin xyz='0 0.1 0'/><mass value='0.5'/><inertia "
      "ixx='0' ixy='0' ixz='0' iyy='0' iyz='0' izz='0'/></inertial></link><joint name='cam' "
      "type='revolute'><parent link='link1'/><child link='camera'/><axis xyz='1 0 0'/><limit "
      "lower='-1' upper='1' effort='1' velocity='1'/></joint>";
  UrdfOptions options;
  options.tip_link = "flange";
  const Model model = load_urdf_string(arm.str(), options);
  EXPECT_NEAR(model.dof_at(0).body.mass_kg, 2.5, 1e-15);
  EXPECT_NEAR(model.dof_at(0).body.p_BCm.y(), 0.1 * 0.5 / 2.5, 1e-15);
}

// A side branch 10 000 links deep (each 1 g, 1 mm further along y) merges into link1 without
// recursion; mass and centre of mass in closed form.
TEST(UrdfLoader, DeepOffPathBranchIsMergedWithoutRecursion) {
  constexpr int kLinks = 10000;
  ArmText arm;
  std::string parent = "link1";
  for (int i = 0; i < kLinks; ++i) {
    const std::string name = "side" + std::to_string(i);
    arm.extra += "<link name='" + name +
                 "'><inertial><mass value='0.001'/><inertia ixx='0' "
                 "ixy='0' ixz='0' iyy='0' iyz='0' izz='0'/></inertial></link><joint name='" +
                 name + "_joint' type='fixed'><parent link='" + parent + "'/><child link='" + name +
                 "'/><origin xyz='0 0.001 0'/></joint>";
    parent = name;
  }
  UrdfOptions options;
  options.tip_link = "flange";
  options.limits.max_links = kLinks + 10;
  options.limits.max_joints = kLinks + 10;
  const Model model = load_urdf_string(arm.str(), options);
  const double branch_mass = 0.001 * kLinks;
  const double branch_com_y = 0.001 * (kLinks + 1) / 2.0;  // mean of 1..N mm
  EXPECT_NEAR(model.dof_at(0).body.mass_kg, 2.0 + branch_mass, 1e-9);
  EXPECT_NEAR(model.dof_at(0).body.p_BCm.y(), branch_mass * branch_com_y / (2.0 + branch_mass),
              1e-9);
}

TEST(UrdfLoader, ContinuousJointGetsFullTurn) {
  ArmText arm;
  arm.joint1_type = "continuous";
  arm.joint1_limit = "<limit effort='1' velocity='2'/>";
  const Model model = load_urdf_string(arm.str());
  EXPECT_TRUE(model.dof_at(0).continuous);
  EXPECT_DOUBLE_EQ(model.dof_at(0).upper, M_PI);
}

TEST(UrdfLoader, VelocityLimitAndArmatureOverrides) {
  ArmText arm;
  arm.joint1_limit = "<limit lower='-2' upper='2' effort='10' velocity='-1'/>";
  EXPECT_EQ(load_error(arm.str()),
            "joint 'joint1': velocity limit -1 must be positive and finite; give <limit "
            "velocity=...> or --velocity-limit joint1=V");
  arm.joint1_limit = "<limit lower='-2' upper='2' effort='10' velocity='0'/>";
  UrdfOptions options;
  options.overrides["joint1"].velocity_limit = 3.0;
  options.overrides["joint2"].armature = 0.25;
  const Model model = load_urdf_string(arm.str(), options);
  EXPECT_DOUBLE_EQ(model.dof_at(0).velocity_limit, 3.0);
  EXPECT_DOUBLE_EQ(model.dof_at(1).armature, 0.25);

  options.overrides["joint1"].velocity_limit = -1.0;
  EXPECT_EQ(load_error(arm.str(), options),
            "joint 'joint1': velocity limit override -1 must be positive and finite");
  options.overrides["joint1"].velocity_limit = 1.0;
  options.overrides["joint2"].armature = NAN;
  EXPECT_EQ(load_error(arm.str(), options),
            "joint 'joint2': armature override nan must be non-negative and finite");
  UrdfOptions unknown;
  unknown.overrides["elbow"].armature = 1.0;
  EXPECT_EQ(load_error(ArmText{}.str(), unknown),
            "override for joint 'elbow' names no movable joint of the chain; joints: 'joint1', "
            "'joint2'");
}

// Velocity limits are needed only by what uses them: the model loads without them, and
// velocity_limits() names every joint lacking one and why.
TEST(UrdfLoader, MissingVelocityLimitsAreRefusedOnlyWhereUsed) {
  ArmText arm;
  arm.joint1_type = "continuous";
  arm.joint1_limit = "";  // a continuous joint may have no <limit> at all
  arm.extra =
      "<link name='tool'/><joint name='joint3' type='revolute'><parent link='flange'/><child "
      "link='tool'/><axis xyz='0 0 1'/><limit lower='-1' upper='1' effort='1' "
      "velocity='0'/></joint>";
  const Model model = load_urdf_string(arm.str());
  ASSERT_EQ(model.dof(), 3);
  EXPECT_EQ(model.dof_at(0).missing_velocity_limit, MissingVelocityLimit::kNoLimitElement);
  EXPECT_EQ(model.dof_at(2).missing_velocity_limit, MissingVelocityLimit::kZeroInUrdf);
  const std::string expected =
      "velocity limits are needed here, but 2 joints have none: 'joint1' (no <limit> element), "
      "'joint3' (<limit velocity=\"0\">); give one per joint with --velocity-limit JOINT=V "
      "(rad/s, m/s if prismatic; velocity_limit_radps of the API's joint overrides)";
  try {
    model.velocity_limits();
    ADD_FAILURE() << "velocity_limits() accepted joints without limits";
  } catch (const InvalidInput& e) {
    EXPECT_EQ(std::string(e.what()), expected);
  }
  UrdfOptions options;
  options.overrides["joint1"].velocity_limit = 2.0;
  options.overrides["joint3"].velocity_limit = 1.0;
  const Model overridden = load_urdf_string(arm.str(), options);
  EXPECT_EQ(overridden.velocity_limits(), (VecX(3) << 2.0, 0.5, 1.0).finished());
}

TEST(UrdfLoader, ZeroMassWithRotationalInertiaWarnsOrFailsInStrictMode) {
  ArmText arm;
  arm.link1_inertial =
      "<inertial><mass value='0'/><inertia ixx='0.1' ixy='0' ixz='0' iyy='0.1' iyz='0' "
      "izz='0.1'/></inertial>";
  const Model model = load_urdf_string(arm.str());
  ASSERT_EQ(model.warnings().size(), 1u);
  EXPECT_EQ(model.warnings()[0],
            "link 'link1': mass 0 with a non-zero rotational inertia (principal moments (0.1, "
            "0.1, 0.1)) is physically impossible; the inertia is kept as given, without mass");
  // The default keeps what it computed before: the rotational inertia, no mass.
  EXPECT_EQ(model.dof_at(0).body.mass_kg, 0.0);
  EXPECT_EQ(model.dof_at(0).body.I_Cm_B, Mat3(0.1 * Mat3::Identity()));
  UrdfOptions strict;
  strict.strict = true;
  EXPECT_EQ(load_error(arm.str(), strict), model.warnings()[0]);
  // A massless link without inertia (a frame) is fine.
  arm.link1_inertial =
      "<inertial><mass value='0'/><inertia ixx='0' ixy='0' ixz='0' iyy='0' iyz='0' "
      "izz='0'/></inertial>";
  EXPECT_TRUE(load_urdf_string(arm.str(), strict).warnings().empty());
}

// A camera on link1 behind a revolute joint, and two mimicking fingers beyond the tip.
std::string arm_with_side_bodies() {
  ArmText arm;
  arm.extra =
      "<link name='camera'><inertial><origin xyz='0 0.1 0'/><mass value='0.5'/><inertia "
      "ixx='0' ixy='0' ixz='0' iyy='0' iyz='0' izz='0'/></inertial></link><joint name='cam' "
      "type='revolute'><parent link='link1'/><child link='camera'/><axis xyz='1 0 0'/><limit "
      "lower='-1' upper='1' effort='1' velocity='1'/></joint>"
      "<link name='lens'/><joint name='lens_joint' type='fixed'><parent link='camera'/><child "
      "link='lens'/></joint>"
      "<link name='finger1'><inertial><origin xyz='0 0 0.02'/><mass value='0.1'/><inertia "
      "ixx='0' ixy='0' ixz='0' iyy='0' iyz='0' izz='0'/></inertial></link><joint "
      "name='finger_joint1' type='prismatic'><parent link='flange'/><child link='finger1'/>"
      "<axis xyz='0 1 0'/><limit lower='0' upper='0.04' effort='1' velocity='0.2'/></joint>"
      "<link name='finger2'><inertial><origin xyz='0 0 0.02'/><mass value='0.1'/><inertia "
      "ixx='0' ixy='0' ixz='0' iyy='0' iyz='0' izz='0'/></inertial></link><joint "
      "name='finger_joint2' type='prismatic'><parent link='flange'/><child link='finger2'/>"
      "<axis xyz='0 -1 0'/><limit lower='0' upper='0.04' effort='1' velocity='0.2'/>"
      "<mimic joint='finger_joint1'/></joint>";
  return arm.str();
}

TEST(UrdfLoader, HeldJointsOffThePathAreReportedAndSettable) {
  UrdfOptions options;
  options.tip_link = "flange";
  const Model model = load_urdf_string(arm_with_side_bodies(), options);
  ASSERT_EQ(model.warnings().size(), 2u);
  EXPECT_EQ(model.warnings()[0],
            "bodies off the base-to-tip path are merged rigidly into the chain with their "
            "joints held: joints 'cam' = 0, 'finger_joint1' = 0, 'finger_joint2' = 0; links "
            "'camera', 'lens', 'finger1', 'finger2'; --hold JOINT=VALUE sets a held position "
            "(rad, m if prismatic)");
  EXPECT_EQ(model.warnings()[1],
            "joint 'finger_joint2' mimics joint 'finger_joint1' (multiplier 1, offset 0); it is "
            "held at 0 = 1 * 0 + 0, following the held 'finger_joint1' (multiplier * leader + "
            "offset)");
  EXPECT_NEAR(model.dof_at(0).body.p_BCm.y(), 0.1 * 0.5 / 2.5, 1e-15);
  EXPECT_EQ(model.dof_at(0).body.p_BCm.z(), 0.0);

  // Camera held at 0.5 rad about x: its centre of mass moves to (0, 0.1 cos 0.5, 0.1 sin 0.5).
  options.overrides["cam"].held = 0.5;
  options.overrides["finger_joint1"].held = 0.03;
  const Model held = load_urdf_string(arm_with_side_bodies(), options);
  EXPECT_NEAR(held.dof_at(0).body.p_BCm.y(), 0.1 * std::cos(0.5) * 0.5 / 2.5, 1e-15);
  EXPECT_NEAR(held.dof_at(0).body.p_BCm.z(), 0.1 * std::sin(0.5) * 0.5 / 2.5, 1e-15);
  // finger1 0.03 m along +y, finger2 (its mimic) 0.03 m along -y: the tip body's centre of mass
  // stays on the axis.
  EXPECT_NEAR(held.dof_at(1).body.p_BCm.y(), 0.0, 1e-15);
  EXPECT_THAT(held.warnings()[0], HasSubstr("joints 'cam' = 0.5, 'finger_joint1' = 0.03, "
                                            "'finger_joint2' = 0.03;"));
  // A mimic held explicitly keeps its own position.
  options.overrides["finger_joint2"].held = 0.0;
  const Model own = load_urdf_string(arm_with_side_bodies(), options);
  EXPECT_NEAR(own.dof_at(1).body.p_BCm.y(), 0.1 * 0.03 / 1.2, 1e-15);
  EXPECT_EQ(own.warnings()[1],
            "joint 'finger_joint2' mimics joint 'finger_joint1' (multiplier 1, offset 0); it is "
            "held at 0 as --hold gives, not at multiplier * 'finger_joint1' + offset");
  options.overrides.erase("finger_joint2");

  UrdfOptions bad;
  bad.tip_link = "flange";
  bad.overrides["joint1"].held = 0.1;
  const std::string held_list = "held joints: 'cam', 'finger_joint1', 'finger_joint2'";
  EXPECT_EQ(load_error(arm_with_side_bodies(), bad),
            "held position for joint 'joint1': it is on the chain from base to tip, so its "
            "position is part of each configuration, not held; " +
                held_list);
  bad.overrides.clear();
  bad.overrides["elbow"].held = 0.1;
  EXPECT_EQ(load_error(arm_with_side_bodies(), bad),
            "held position for joint 'elbow': the URDF has no such joint; " + held_list);
  bad.overrides.clear();
  bad.overrides["lens_joint"].held = 0.1;
  EXPECT_EQ(load_error(arm_with_side_bodies(), bad),
            "held position for joint 'lens_joint': it is fixed; " + held_list);
  bad.overrides.clear();
  bad.overrides["cam"].held = 1.5;
  EXPECT_EQ(load_error(arm_with_side_bodies(), bad),
            "held position of joint 'cam': 1.5 is outside its limits [-1, 1]");
  bad.overrides["cam"].held = NAN;
  EXPECT_EQ(load_error(arm_with_side_bodies(), bad),
            "held position of joint 'cam': nan is not finite");
}

TEST(UrdfLoader, FloatingRootSuggestsTheBaseLink) {
  ArmText arm;
  arm.joint1_type = "floating";
  EXPECT_THAT(load_error(arm.str()),
              HasSubstr("joint 'joint1' is floating; only revolute, continuous, prismatic and "
                        "fixed joints are supported on the path from base to tip; to use the "
                        "chain it carries, start there with --base link1 (base_link = 'link1' "
                        "over the API)"));
  UrdfOptions options;
  options.base_link = "link1";
  EXPECT_EQ(load_urdf_string(arm.str(), options).dof(), 1);
}

TEST(UrdfLoader, ImplausibleScaleIsWarnedAbout) {
  // The arm in millimetres and grams: reach hypot(300, 150) mm read as metres.
  ArmText arm;
  arm.joint1_origin = "<origin xyz='0 0 100'/>";
  arm.link1_inertial =
      "<inertial><mass value='20000'/><inertia ixx='0.1' ixy='0' ixz='0' iyy='0.1' iyz='0' "
      "izz='0.1'/></inertial>";
  std::string text = arm.str();
  for (const auto& [from, to] : std::vector<std::pair<std::string, std::string>>{
           {"xyz='0.3 0 0'", "xyz='300 0 0'"}, {"xyz='0 0 0.05'", "xyz='0 0 50'"}}) {
    text.replace(text.find(from), from.size(), to);
  }
  const Model model = load_urdf_string(text);
  ASSERT_EQ(model.warnings().size(), 2u);
  EXPECT_EQ(model.warnings()[0],
            "the tip is " + format_number(std::sqrt(300.0 * 300.0 + 150.0 * 150.0)) +
                " m from the base at the zero configuration, more than 20 m: are the URDF's "
                "lengths in millimetres?");
  EXPECT_EQ(model.warnings()[1],
            "the links the chain moves weigh 20001 kg in all, more than 10000 kg: are the "
            "URDF's masses in grams?");
}

TEST(Model, ConfigurationsOutsideTheLimitsNameJointValueAndLimits) {
  ArmText arm;
  arm.joint1_type = "continuous";
  const Model model = load_urdf_string(arm.str());
  auto error = [&](const VecX& q) -> std::string {
    try {
      model.check_configuration_in_limits(q, "q");
    } catch (const InvalidInput& e) {
      return e.what();
    }
    return "no error";
  };
  EXPECT_EQ(error((VecX(2) << 7.0, 0.5).finished()), "no error");  // continuous: no limits
  EXPECT_EQ(error((VecX(2) << 0.0, 0.0).finished()), "no error");  // at a limit
  EXPECT_EQ(error((VecX(2) << 0.0, 0.6).finished()),
            "q[1] = 0.6 is outside the limits [0, 0.5] m of joint 'joint2'");
  EXPECT_EQ(error((VecX(2) << 0.0, -1e-12).finished()),
            "q[1] = -1e-12 is outside the limits [0, 0.5] m of joint 'joint2'");
  EXPECT_EQ(error((VecX(1) << 0.0).finished()), "q has 1 values but the robot has 2 joints");
  const Model revolute = load_urdf_string(ArmText{}.str());
  try {
    revolute.check_configuration_in_limits((VecX(2) << -2.5, 0.1).finished(), "q0");
    ADD_FAILURE();
  } catch (const InvalidInput& e) {
    EXPECT_STREQ(e.what(), "q0[0] = -2.5 is outside the limits [-2, 2] rad of joint 'joint1'");
  }
}

TEST(UrdfLoader, RejectsBadMass) {
  ArmText arm;
  arm.link1_inertial =
      "<inertial><mass value='-2'/><inertia ixx='0.1' ixy='0' ixz='0' iyy='0.1' iyz='0' "
      "izz='0.1'/></inertial>";
  EXPECT_EQ(load_error(arm.str()), "link 'link1': mass -2 must be non-negative and finite");
  arm.link1_inertial =
      "<inertial><mass value='nan'/><inertia ixx='0.1' ixy='0' ixz='0' iyy='0.1' iyz='0' "
      "izz='0.1'/></inertial>";
  EXPECT_EQ(load_error(arm.str()),
            "URDF could not be parsed: Inertial: mass [nan] is not a float; Could not parse "
            "inertial element for Link [link1]");
  arm.link1_inertial =
      "<inertial><mass value='inf'/><inertia ixx='0.1' ixy='0' ixz='0' iyy='0.1' iyz='0' "
      "izz='0.1'/></inertial>";
  EXPECT_THAT(load_error(arm.str()), HasSubstr("mass [inf] is not a float"));
}

TEST(UrdfLoader, RejectsInertiaThatIsNotPositiveSemiDefinite) {
  ArmText arm;
  arm.link1_inertial =
      "<inertial><mass value='2'/><inertia ixx='0.1' ixy='0.5' ixz='0' iyy='0.1' iyz='0' "
      "izz='0.1'/></inertial>";
  EXPECT_THAT(load_error(arm.str()),
              HasSubstr("link 'link1': inertia is not positive semi-definite (principal "
                        "moments (-0.3999"));
  arm.link1_inertial =
      "<inertial><mass value='2'/><inertia ixx='nan' ixy='0' ixz='0' iyy='0.1' iyz='0' "
      "izz='0.1'/></inertial>";
  EXPECT_THAT(load_error(arm.str()),
              HasSubstr("Could not parse inertial element for Link [link1]"));
}

TEST(UrdfLoader, TriangleInequalityWarnsOrFailsInStrictMode) {
  ArmText arm;
  arm.link1_inertial =
      "<inertial><mass value='2'/><inertia ixx='0' ixy='0' ixz='0' iyy='0.35' iyz='0' "
      "izz='0'/></inertial>";
  const Model model = load_urdf_string(arm.str());
  ASSERT_EQ(model.warnings().size(), 1u);
  EXPECT_THAT(model.warnings()[0],
              HasSubstr("link 'link1': principal moments (0, 0, 0.35) violate the triangle "
                        "inequality"));
  UrdfOptions strict;
  strict.strict = true;
  EXPECT_THAT(load_error(arm.str(), strict), HasSubstr("violate the triangle inequality"));
}

TEST(UrdfLoader, RejectsNonFiniteGeometry) {
  ArmText arm;
  arm.joint1_origin = "<origin xyz='0 nan 0.1' rpy='0 0 0'/>";
  EXPECT_THAT(load_error(arm.str()),
              HasSubstr("Unable to parse component [nan] to a double (while parsing a vector "
                        "value); Malformed parent origin element for joint [joint1]"));
  arm = ArmText{};
  arm.joint1_axis = "<axis xyz='0 0 0'/>";
  EXPECT_THAT(load_error(arm.str()), HasSubstr("joint 'joint1'"));
  arm = ArmText{};
  arm.joint1_limit = "<limit lower='2' upper='-2' effort='10' velocity='1'/>";
  EXPECT_EQ(load_error(arm.str()),
            "joint 'joint1': limit lower = 2, upper = -2 is not a finite interval");
}

TEST(UrdfLoader, RejectsUnsupportedJointTypes) {
  ArmText arm;
  arm.joint1_type = "floating";
  EXPECT_THAT(load_error(arm.str()), HasSubstr("joint 'joint1' is floating; only revolute"));
  arm.joint1_type = "planar";
  EXPECT_THAT(load_error(arm.str()), HasSubstr("joint 'joint1' is planar"));
  arm = ArmText{};
  arm.joint1_limit += "<mimic joint='joint2' multiplier='1'/>";
  EXPECT_THAT(load_error(arm.str()), HasSubstr("joint 'joint1' mimics joint 'joint2'"));
}

TEST(UrdfLoader, UnknownOrAmbiguousLinksListCandidates) {
  UrdfOptions options;
  options.base_link = "world";
  EXPECT_EQ(load_error(ArmText{}.str(), options),
            "base link 'world' is not in the URDF; links: 'base', 'flange', 'link1', 'link2'");
  options = {};
  options.tip_link = "tool";
  EXPECT_EQ(load_error(ArmText{}.str(), options),
            "tip link 'tool' is not in the URDF; leaf links: 'flange'");
  ArmText two_leaves;
  two_leaves.extra =
      "<link name='sensor'/><joint name='s' type='fixed'><parent link='link1'/><child "
      "link='sensor'/></joint>";
  EXPECT_EQ(load_error(two_leaves.str()),
            "the URDF has 2 leaf links that a joint moves below base 'base'; choose the tip with "
            "--tip LINK (tip_link over the API) among: 'flange', 'sensor'");
  options = {};
  options.base_link = "link2";
  options.tip_link = "link1";
  EXPECT_EQ(load_error(ArmText{}.str(), options),
            "tip link 'link1' is not below base link 'link2'");
}

TEST(UrdfLoader, ParserErrorsAreReported) {
  EXPECT_THAT(load_error("this is not xml"), HasSubstr("URDF could not be parsed"));
  ArmText duplicate;
  duplicate.extra = "<link name='link1'/>";
  EXPECT_THAT(load_error(duplicate.str()), HasSubstr("link1"));
  ArmText missing;
  missing.extra =
      "<joint name='ghost' type='fixed'><parent link='link2'/><child link='nowhere'/></joint>";
  EXPECT_THAT(load_error(missing.str()), HasSubstr("nowhere"));
  // A cycle: link1 is made a child of link2 again.
  ArmText cycle;
  cycle.extra =
      "<joint name='loop' type='fixed'><parent link='link2'/><child link='link1'/></joint>";
  EXPECT_EQ(load_error(cycle.str()),
            "link 'link1' is the child of two joints, 'joint1' and 'loop' (a kinematic loop)");
}

TEST(UrdfLoader, NoMovableJointAndLinkLimit) {
  const std::string fixed_only =
      "<robot name='r'><link name='a'/><link name='b'/><joint name='j' type='fixed'><parent "
      "link='a'/><child link='b'/></joint></robot>";
  EXPECT_EQ(load_error(fixed_only), "no movable joint between base link 'a' and tip link 'b'");
  UrdfOptions options;
  options.limits.max_links = 3;
  EXPECT_EQ(load_error(ArmText{}.str(), options),
            "the URDF has 4 links, more than the limit max_links = 3");
}

// TinyXML reads past the end of its text after a multi-byte sequence cut at the end, and
// stops at a NUL byte as if the document ended: both are refused before parsing.
TEST(UrdfLoader, TextThatIsNotUtf8OrHoldsANulByteIsRefusedBeforeParsing) {
  const std::string arm = ArmText{}.str();
  EXPECT_EQ(load_error("<?xml version='1.0'?>\n<robot name='r'><link name='a'/>x\xE2"),
            "the URDF is not valid UTF-8 at byte 55 (0xE2): a URDF is read as UTF-8, so save it "
            "in that encoding");
  EXPECT_EQ(load_error(arm + "\xC3("), "the URDF is not valid UTF-8 at byte " +
                                           std::to_string(arm.size()) +
                                           " (0xC3): a URDF is read as UTF-8, so save it in that "
                                           "encoding");
  EXPECT_EQ(load_error(arm + std::string(1, '\0') + "<robot/>"),
            "the URDF has a NUL byte at byte " + std::to_string(arm.size()) +
                ", which XML text cannot hold: the file is not a text file, or it was cut or "
                "written in UTF-16");
  // Valid multi-byte text, a byte-order mark included, is read as before.
  EXPECT_NO_THROW(load_urdf_string("\xEF\xBB\xBF" + arm + "<!-- \xC3\xA9 \xF0\x9F\xA4\x96 -->"));
}

TEST(UrdfLoader, MissingFile) {
  try {
    load_urdf_file("/nonexistent/robot.urdf");
    FAIL();
  } catch (const InvalidInput& e) {
    EXPECT_STREQ(e.what(), "cannot read URDF file '/nonexistent/robot.urdf'");
  }
  try {
    load_urdf_file(SAFETYMAP_SOURCE_DIR);
    FAIL();
  } catch (const InvalidInput& e) {
    EXPECT_EQ(e.what(), "cannot read URDF file '" + std::string(SAFETYMAP_SOURCE_DIR) +
                            "': it is a directory");
  }
}

}  // namespace
}  // namespace safetymap
