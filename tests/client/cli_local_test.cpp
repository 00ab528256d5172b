// The safetymap binary's local commands, run as a user would: JSON lines, exit codes, messages.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <sys/wait.h>
#include <unistd.h>
#include <cstdio>
#include <fstream>
#include <sstream>
#include <string>
#include <tuple>
#include <vector>

#include "core/dynamics/dynamics.hpp"
#include "core/model/urdf_loader.hpp"
#include "tests/support/cli_run.hpp"

namespace {

using ::testing::EndsWith;
using ::testing::HasSubstr;
using ::testing::Not;
using ::testing::StartsWith;

using safetymap::testing::CliRun;
using safetymap::testing::occurrences;

CliRun run(const std::string& args) {
  return safetymap::testing::run_cli(args);
}

const std::string kPuma = std::string(SAFETYMAP_SOURCE_DIR) + "/robots/puma560.urdf";
const std::string kFixtures = std::string(SAFETYMAP_SOURCE_DIR) + "/tests/fixtures/";

bool exists(const std::string& path) {
  return std::ifstream(path).good();
}

TEST(CliLocal, InspectPrintsEveryKeyAndMatchesTheLibrary) {
  const CliRun r =
      run("local inspect --urdf " + kPuma + " --q 0.1,0.5,-0.5,0.2,0.3,0.4 --u 0,1,0 --json");
  ASSERT_EQ(r.status, 0) << r.err;
  for (const char* key :
       {"\"dof\":6", "\"joint_names\":[\"joint1\"", "\"tip_position_m\":[", "\"tip_rotation\":[[",
        "\"jacobian\":[[", "\"mass_matrix\":[[", "\"pseudo_kinetic_energy\":[[",
        "\"reflected_mass_kg\":", "\"direction_reachable\":true"}) {
    EXPECT_THAT(r.out, HasSubstr(key));
  }
  using namespace safetymap;
  const Model model = load_urdf_file(kPuma);
  Workspace ws(model);
  VecX q(6);
  q << 0.1, 0.5, -0.5, 0.2, 0.3, 0.4;
  compute_dynamics(model, ws, q);
  char expected[64];
  std::snprintf(expected, sizeof(expected), "\"reflected_mass_kg\":%.17g",
                reflected_mass(ws.K_pseudo, Vec3::UnitY()).mass_kg);
  EXPECT_THAT(r.out, HasSubstr(expected));
  EXPECT_THAT(r.err, HasSubstr("warning: link 'link1'"));
}

TEST(CliLocal, QFileGivesOneLinePerConfiguration) {
  const std::string path = ::testing::TempDir() + "qs.txt";
  std::ofstream(path) << "0,0,0,0,0.1,0\n# comment\n\n0.1,0.2,0.3,0.4,0.5,0.6\n0,1,-1,0,1,0\n";
  const CliRun r = run("local inspect --robot puma560 --q-file " + path + " --json");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(std::count(r.out.begin(), r.out.end(), '\n'), 3);
}

// A batch for people: one table, a row per configuration and point, with the configuration's
// index; --csv the same records in full precision, equal to the JSON figures.
TEST(CliLocal, BatchQueryIsATableWithTheConfigurationIndex) {
  const std::string path = ::testing::TempDir() + "cli_local_batch_" + std::to_string(getpid());
  std::ofstream(path) << "0.1,0.5,-0.5,0.2,0.3,0.4\n0,0.2,0.1,0,0.4,0\n0.3,0.8,-1.2,0.4,0.9,0.2\n";
  const std::string query = "local query --robot puma560 --u 1,0,0 --q-file " + path +
                            " --payload-mass 2 --poi tool=0,0,0.1";
  CliRun r = run(query);
  ASSERT_EQ(r.status, 0) << r.err;
  std::vector<std::string> lines;
  {
    std::istringstream in(r.out);
    for (std::string line; std::getline(in, line);) lines.push_back(line);
  }
  ASSERT_EQ(lines.size(), 1u + 3u * 2u);
  EXPECT_EQ(lines[0], "index  point  reflected_mass_kg  omega_zero_mps  omega_free_mps");
  EXPECT_THAT(lines[1], StartsWith("0      tip    "));
  EXPECT_THAT(lines[2], StartsWith("0      tool   "));
  EXPECT_THAT(lines[5], StartsWith("2      tip    "));
  r = run(query + " --csv");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_THAT(r.out, StartsWith("index,point,reflected_mass_kg,omega_zero_mps,omega_free_mps\r\n"));
  const CliRun json = run(query + " --json");
  ASSERT_EQ(json.status, 0) << json.err;
  // The third configuration's tip mass, in both: the CSV cell is the JSON number's text.
  const std::string third = json.out.substr(json.out.rfind("{\"q\""));
  const std::string key = "\"reflected_mass_kg\":";
  const std::string mass = third.substr(third.find(key) + key.size());
  EXPECT_THAT(r.out, HasSubstr("\r\n2,tip," + mass.substr(0, mass.find(',')) + ","));
  // One configuration keeps its sentence.
  r = run("local query --robot puma560 --u 1,0,0 --q 0.1,0.5,-0.5,0.2,0.3,0.4");
  EXPECT_THAT(r.out, StartsWith("reflected mass at tip (kg): "));
  std::remove(path.c_str());
}

TEST(CliLocal, UnreachableDirectionIsNull) {
  // A 2-joint planar arm cannot move its tip along z.
  const std::string path = ::testing::TempDir() + "planar.urdf";
  std::ofstream(path)
      << "<robot name='p'><link name='b'/><joint name='j1' type='revolute'><parent link='b'/>"
         "<child link='l1'/><axis xyz='0 0 1'/><limit lower='-3' upper='3' effort='1' "
         "velocity='1'/></joint><link name='l1'><inertial><origin xyz='0.4 0 0'/><mass "
         "value='1'/><inertia ixx='0' ixy='0' ixz='0' iyy='0' iyz='0' izz='0.01'/></inertial>"
         "</link><joint name='j2' type='revolute'><parent link='l1'/><child link='l2'/><origin "
         "xyz='0.4 0 0'/><axis xyz='0 0 1'/><limit lower='-3' upper='3' effort='1' "
         "velocity='1'/></joint><link name='l2'><inertial><origin xyz='0.3 0 0'/><mass "
         "value='1'/><inertia ixx='0' ixy='0' ixz='0' iyy='0' iyz='0' izz='0.01'/></inertial>"
         "</link></robot>";
  CliRun r = run("local inspect --urdf " + path + " --q 0,1 --u 0,0,1 --json");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_THAT(r.out, HasSubstr("\"reflected_mass_kg\":null,\"direction_reachable\":false"));
  // One word wherever people (and CSV) read it, one JSON value.
  r = run("local inspect --urdf " + path + " --q 0,1 --u 0,0,1");
  EXPECT_THAT(r.out, HasSubstr("\nreflected mass (kg): unreachable\n"));
  r = run("local query --urdf " + path + " --q 0,1 --u 0,0,1");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_THAT(r.out, StartsWith("reflected mass at tip (kg): unreachable  max velocity "
                                "omega_zero / omega_free (m/s): 0 / 0\n"));
  r = run("local query --urdf " + path + " --q 0,1 --u 0,0,1 --json");
  EXPECT_THAT(r.out, HasSubstr("\"reflected_mass_kg\":null,\"direction_reachable\":false"));
  r = run("local query --urdf " + path + " --q 0,1 --u 0,0,1 --csv");
  EXPECT_THAT(r.out, HasSubstr("\r\n0,tip,unreachable,0,0\r\n"));
  // Fewer than 6 joints: omega_zero says why it is 0.
  r = run("local query --urdf " + path + " --q 0,1 --u 1,0,0");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_THAT(r.out, HasSubstr("\n  omega_zero: with 2 joints the tip's angular velocity cannot be "
                               "held at zero while it moves along u (that needs 6 joints in "
                               "general); omega_free lets it turn\n"));
  r = run("local query --robot puma560 --q 0.1,0.5,-0.5,0.2,0.3,0.4 --u 1,0,0");
  EXPECT_THAT(r.out, Not(HasSubstr("omega_zero: with")));
}

TEST(CliLocal, QueryPrintsTheDocumentedKeys) {
  const CliRun r =
      run("local query --robot puma560 --q 0.2,0.6,-0.8,0.3,0.5,0.1 --u 1,0,0 "
          "--payload-mass 2 --payload-com 0.05,0.01,0.015 --payload-inertia "
          "0.2,0.3,0.4,0,0,0 --poi 0.1,0,0.1 --poi 0,0,0.2 --axis 0,0,1 --method "
          "point_mass --json");
  ASSERT_EQ(r.status, 0) << r.err;
  for (const char* key :
       {"\"reflected_mass_kg\":", "\"poi_reflected_mass_kg\":[", "\"method_reflected_mass_kg\":",
        "\"method_relative_error\":", "\"max_velocity_mps\":{\"omega_zero\":", "\"omega_free\":",
        "\"omega_axis\":", "\"lever_arm\":", "\"pseudo_inverse\":", "\"worst_case_component\":",
        "\"poi_max_velocity_mps\":[{", "\"joint_velocity_radps\":{\"omega_zero\":["}) {
    EXPECT_THAT(r.out, HasSubstr(key));
  }
}

TEST(CliLocal, ErrorsNameTheInput) {
  CliRun r = run("local inspect --robot puma560 --q 1,2,3 --json");
  EXPECT_EQ(r.status, 2);
  EXPECT_THAT(r.err, HasSubstr("--q: '1,2,3' must be 6 comma-separated numbers"));
  r = run("local inspect --robot puma560 --q 0,0,0,0,0,abc");
  EXPECT_EQ(r.status, 2);
  EXPECT_THAT(r.err, HasSubstr("--q: 'abc' is not a number"));
  r = run("local inspect --robot nosuchbot --q 0");
  EXPECT_EQ(r.status, 1);
  EXPECT_THAT(r.err,
              HasSubstr("robot 'nosuchbot' is not shipped; shipped robots: panda, puma560, ur5e"));
  r = run("local inspect --urdf /no/such.urdf --q 0");
  EXPECT_EQ(r.status, 2);
  EXPECT_EQ(r.err,
            "safetymap local inspect: --urdf: cannot read '/no/such.urdf': No such file or "
            "directory\n");
  r = run("local query --robot puma560 --q 0,0,0,0,0,0 --u 0,0,0");
  EXPECT_EQ(r.status, 1);
  EXPECT_THAT(r.err, HasSubstr("u = (0, 0, 0) must be a finite non-zero vector"));
  r = run("local query --robot puma560 --q 0,0,0,0,0,0 --u 1,0,0 --payload-mass -1");
  EXPECT_THAT(r.err, HasSubstr("payload.mass_kg = -1 must be positive and finite"));
  r = run("local query --robot puma560 --q 0,0,0,0,0,0 --u 1,0,0 --method magic");
  EXPECT_EQ(r.status, 2);
  EXPECT_THAT(r.err, HasSubstr("--method 'magic' is unknown; use exact, schur, rotation_locked or "
                               "point_mass\n"));  // only what a query accepts
  r = run("local query --robot puma560 --q 0,0,0,0,0,0 --u 1,0,0 --method from_scratch");
  EXPECT_EQ(r.status, 2);
  EXPECT_THAT(r.err, HasSubstr("--method 'from_scratch' is a test reference, not a query method"));
  r = run("local inspect --robot puma560 --q 0,0,0,0,0,0 --frobnicate 1");
  EXPECT_EQ(r.status, 2);
  EXPECT_THAT(r.err, HasSubstr("unknown flag --frobnicate"));
  r = run("local inspect --robot puma560 --q 0,0,0,0,0,0 --velocity-limit joint9=1");
  EXPECT_THAT(r.err, HasSubstr("override for joint 'joint9' names no movable joint"));
  r = run("local query --robot puma560 --q 0,0,0,0,0,0");
  EXPECT_THAT(r.err, HasSubstr("flag --u is required"));
}

TEST(CliLocal, ShapeAndContactFlagErrorsNameTheFlag) {
  const std::string q = "local query --robot puma560 --q 0.3,0.8,-1.2,0.4,0.9,0.2 --u 1,0,0 ";
  CliRun r = run(q + "--payload-mass 1 --payload-box 0,0,0,1,1,1 --payload-sphere 0,0,0,1");
  EXPECT_EQ(r.status, 2);
  EXPECT_THAT(r.err, HasSubstr("give one payload shape; got --payload-box and --payload-sphere"));
  r = run(q + "--payload-mass 1 --payload-contact sternum:1");
  EXPECT_EQ(r.status, 2);
  EXPECT_THAT(r.err, HasSubstr("--payload-contact is the contact of the payload shape's leading "
                               "point; give a shape too"));
  r = run(q + "--payload-box 0,0,0,0.1,0.1,0.1");
  EXPECT_THAT(r.err, HasSubstr("--payload-mass is required with a payload"));
  r = run(q + "--payload-mass 1 --payload-box 0,0,0,0.1,0.1");
  EXPECT_THAT(r.err, HasSubstr("--payload-box: expected 6 numbers cx,cy,cz,hx,hy,hz or 9"));
  r = run(q + "--payload-mass 1 --payload-hull 0,0,0,1");
  EXPECT_THAT(r.err, HasSubstr("--payload-hull: expected x,y,z triples; got 4 numbers"));
  r = run(q + "--poi edge=0,0,0.1@sternum");
  EXPECT_EQ(r.status, 2);
  EXPECT_THAT(r.err, HasSubstr("--poi edge: expected LOCATION:AREA_CM2 (e.g. sternum:2.5), got "
                               "'sternum'"));
  r = run(q + "--poi edge=0,0,0.1@sternun:2");
  EXPECT_EQ(r.status, 1);
  EXPECT_THAT(r.err, HasSubstr("points[0].contact.location = 'sternun' is not a body location"));
  r = run(q + "--payload-mass 1 --payload-sphere 0,0,0.1,-0.05");
  EXPECT_EQ(r.status, 1);
  EXPECT_THAT(r.err, HasSubstr("payload.shape.sphere.radius_m = -0.05"));
}

// `local query` validates its payload once (engine::validate_query returns its warnings): each
// of the payload's warnings is printed once, in validate_payload's order.
TEST(CliLocal, QueryPrintsThePayloadsWarningsOnce) {
  const CliRun r =
      run("local query --robot puma560 --q 0.3,0.8,-1.2,0.4,0.9,0.2 --u 1,0,0 --payload-mass 2 "
          "--payload-inertia 0.1,0.1,0.5,0,0,0 --payload-box 0.02,0,0.08,0.04,0.03,0.06");
  ASSERT_EQ(r.status, 0) << r.err;
  const std::string triangle = "warning: payload.inertia_kgm2 violates the triangle inequality";
  const std::string shape = "warning: payload.shape: its leading point";
  const std::size_t first = r.err.find(triangle);
  const std::size_t second = r.err.find(shape);
  ASSERT_NE(first, std::string::npos) << r.err;
  ASSERT_NE(second, std::string::npos) << r.err;
  EXPECT_LT(first, second);
  EXPECT_EQ(r.err.find(triangle, first + 1), std::string::npos) << r.err;
  EXPECT_EQ(r.err.find(shape, second + 1), std::string::npos) << r.err;
}

TEST(CliLocal, ArmatureFileRaisesTheMassMatrixDiagonal) {
  const CliRun plain = run("local inspect --robot puma560 --q 0,0,0,0,0.3,0 --json");
  const CliRun geared =
      run("local inspect --robot puma560 --q 0,0,0,0,0.3,0 --armature-file " +
          std::string(SAFETYMAP_SOURCE_DIR) + "/robots/puma560.armature.json --json");
  ASSERT_EQ(geared.status, 0) << geared.err;
  EXPECT_NE(plain.out, geared.out);
  EXPECT_THAT(geared.out, StartsWith("{\"dof\":6"));
}

TEST(CliLocal, MinimizeMassOnTheRedundantPanda) {
  CliRun r = run("local minimize-mass --robot panda --q 0,-0.5,0,-2,0,1.8,0.7 --u 1,0,0 --json");
  ASSERT_EQ(r.status, 0) << r.err;
  const auto number = [&](const std::string& key) {
    const auto at = r.out.find("\"" + key + "\":");
    EXPECT_NE(at, std::string::npos) << key;
    return std::strtod(r.out.c_str() + at + key.size() + 3, nullptr);
  };
  EXPECT_LT(number("reflected_mass_after_kg"), number("reflected_mass_before_kg"));
  EXPECT_LT(number("position_error_m"), 1e-6);
  EXPECT_GT(number("safe_velocity_gain_mps"), 0.0);
  r = run("local minimize-mass --robot puma560 --q 0,0.5,-0.5,0,0.3,0 --u 1,0,0");
  EXPECT_EQ(r.status, 1);
  EXPECT_THAT(r.err, HasSubstr("no redundancy: 'puma560' has 6 joints"));
}

// ---- Robots as users bring them: public-style URDFs with their usual defects ----

// An iiwa-like arm: iiwa_link_0..7 joined by iiwa_joint_1..7 (limits +-2.967, joint 2 +-2.094)
// and a fixed iiwa_link_ee; `extra` is appended inside <robot>, `head` before the first link.
std::string iiwa_like(const std::string& extra = "", const std::string& head = "",
                      const std::string& velocity2 = "1.71") {
  std::string text = "<robot name='iiwa'>" + head + "<link name='iiwa_link_0'/>";
  for (int i = 1; i <= 7; ++i) {
    const std::string n = std::to_string(i), parent = "iiwa_link_" + std::to_string(i - 1);
    const std::string limit = i == 2 ? "2.094" : "2.967";
    text += "<link name='iiwa_link_" + n + "'><inertial><origin xyz='0 0.03 0.1'/><mass value='" +
            (i < 4 ? "3" : "1.5") +
            "'/><inertia ixx='0.02' ixy='0' ixz='0' iyy='0.02' iyz='0' izz='0.01'/></inertial>"
            "</link><joint name='iiwa_joint_" +
            n + "' type='revolute'><parent link='" + parent + "'/><child link='iiwa_link_" + n +
            "'/><origin xyz='0 0 0.17' rpy='" + (i % 2 ? "1.5708" : "-1.5708") +
            " 0 0'/><axis xyz='0 0 1'/><limit lower='-" + limit + "' upper='" + limit +
            "' effort='100' velocity='" + (i == 2 ? velocity2 : "1.71") + "'/></joint>";
  }
  return text +
         "<link name='iiwa_link_ee'/><joint name='iiwa_joint_ee' type='fixed'><parent "
         "link='iiwa_link_7'/><child link='iiwa_link_ee'/><origin xyz='0 0 0.126'/></joint>" +
         extra + "</robot>";
}

// A gripper on iiwa_link_7 as the pybullet Panda has it: a massless link with an inertia and
// two prismatic fingers, the second mimicking the first.
const std::string kHand =
    "<link name='hand'><inertial><mass value='0'/><inertia ixx='0.1' ixy='0' ixz='0' iyy='0.1' "
    "iyz='0' izz='0.1'/></inertial></link><joint name='hand_joint' type='fixed'><parent "
    "link='iiwa_link_7'/><child link='hand'/><origin xyz='0 0 0.1'/></joint>"
    "<link name='finger_left'><inertial><origin xyz='0 0.01 0.02'/><mass value='0.1'/><inertia "
    "ixx='1e-5' ixy='0' ixz='0' iyy='1e-5' iyz='0' izz='1e-5'/></inertial></link><joint "
    "name='finger_joint1' type='prismatic'><parent link='hand'/><child link='finger_left'/><axis "
    "xyz='0 1 0'/><limit lower='0' upper='0.04' effort='20' velocity='0.2'/></joint>"
    "<link name='finger_right'><inertial><origin xyz='0 -0.01 0.02'/><mass value='0.1'/><inertia "
    "ixx='1e-5' ixy='0' ixz='0' iyy='1e-5' iyz='0' izz='1e-5'/></inertial></link><joint "
    "name='finger_joint2' type='prismatic'><parent link='hand'/><child link='finger_right'/>"
    "<axis xyz='0 -1 0'/><limit lower='0' upper='0.04' effort='20' velocity='0.2'/><mimic "
    "joint='finger_joint1'/></joint>";

std::string write_urdf(const std::string& name, const std::string& text) {
  const std::string path = ::testing::TempDir() + name + "_" + std::to_string(getpid()) + ".urdf";
  std::ofstream(path) << text;
  return path;
}

TEST(CliLocal, ConfigurationOutsideTheLimitsIsAnErrorEverywhere) {
  const std::string urdf = write_urdf("iiwa_limits", iiwa_like());
  const std::string q_out = " --q 5,0,0,0,0,0,0";
  const std::string message =
      "= 5 is outside the limits [-2.967, 2.967] rad of joint 'iiwa_joint_1'";
  CliRun r = run("local inspect --urdf " + urdf + q_out);
  EXPECT_EQ(r.status, 1);
  EXPECT_THAT(r.err, HasSubstr("invalid input: q[0] " + message));
  EXPECT_EQ(r.out, "");
  r = run("local query --urdf " + urdf + q_out + " --u 1,0,0");
  EXPECT_EQ(r.status, 1);
  EXPECT_THAT(r.err, HasSubstr("invalid input: q[0] " + message));
  r = run("local minimize-mass --urdf " + urdf + q_out + " --u 1,0,0");
  EXPECT_EQ(r.status, 1);
  EXPECT_THAT(r.err, HasSubstr("invalid input: q0[0] " + message));
  // The second line of a --q-file is out of the limits of joint 2 (+-2.094).
  const std::string qs = ::testing::TempDir() + "iiwa_qs_" + std::to_string(getpid()) + ".txt";
  std::ofstream(qs) << "0.5,0.5,0,0,0,0,0\n0,-2.1,0,0,0,0,0\n";
  r = run("local inspect --urdf " + urdf + " --q-file " + qs + " --json");
  EXPECT_EQ(r.status, 1);
  EXPECT_THAT(r.err, HasSubstr("q[1] = -2.1 is outside the limits [-2.094, 2.094] rad of joint "
                               "'iiwa_joint_2'"));
  // At the limits themselves, and on a model without any defect: no warning at all.
  r = run("local query --urdf " + urdf + " --q 2.967,-2.094,0,0,0,0,0 --u 1,0,0 --json");
  EXPECT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(r.err, "");
}

TEST(CliLocal, GripperIsHeldMergedAndReported) {
  const std::string urdf = write_urdf("iiwa_hand", iiwa_like(kHand));
  const std::string args =
      " --urdf " + urdf + " --tip iiwa_link_ee --q 0.1,0.2,0.3,0.4,0.5,0.6,0.7 --json";
  const CliRun plain = run("local inspect" + args);
  ASSERT_EQ(plain.status, 0) << plain.err;
  EXPECT_THAT(plain.err,
              HasSubstr("warning: link 'hand': mass 0 with a non-zero rotational inertia "
                        "(principal moments (0.1, 0.1, 0.1)) is physically impossible"));
  EXPECT_THAT(plain.err,
              HasSubstr("warning: bodies off the base-to-tip path are merged rigidly into the "
                        "chain with their joints held: joints 'finger_joint1' = 0, "
                        "'finger_joint2' = 0; links 'finger_left', 'finger_right'; --hold "
                        "JOINT=VALUE sets a held position (rad, m if prismatic)\n"));
  EXPECT_THAT(plain.err, HasSubstr("warning: joint 'finger_joint2' mimics joint 'finger_joint1' "
                                   "(multiplier 1, offset 0); it is held at 0 = 1 * 0 + 0, "
                                   "following the held 'finger_joint1' (multiplier * leader + "
                                   "offset)\n"));

  CliRun r = run("local inspect --strict" + args);
  EXPECT_EQ(r.status, 1);
  EXPECT_THAT(r.err, HasSubstr("invalid input: link 'hand': mass 0 with a non-zero rotational "
                               "inertia"));

  // Opening both fingers moves their mass: a different mass matrix.
  const CliRun open =
      run("local inspect" + args + " --hold finger_joint1=0.04 --hold finger_joint2=0.04");
  ASSERT_EQ(open.status, 0) << open.err;
  EXPECT_THAT(open.err, HasSubstr("joints 'finger_joint1' = 0.04, 'finger_joint2' = 0.04;"));
  EXPECT_NE(open.out, plain.out);
  // Holding them at 0 explicitly is the default.
  const CliRun closed = run("local inspect" + args + " --hold finger_joint1=0");
  EXPECT_EQ(closed.out, plain.out);

  const std::vector<std::tuple<std::string, int, std::string>> refused = {
      {"iiwa_joint_3=0.1", 1,
       "held position for joint 'iiwa_joint_3': it is on the chain from base to tip"},
      {"thumb=0.1", 1,
       "held position for joint 'thumb': the URDF has no such joint; held joints: "
       "'finger_joint1', 'finger_joint2'"},
      {"finger_joint1=0.05", 1,
       "held position of joint 'finger_joint1': 0.05 is outside its limits [0, 0.04]"},
      {"finger_joint1", 2, "--hold: 'finger_joint1' must be JOINT=VALUE"},
  };
  for (const auto& [hold, status, message] : refused) {
    r = run("local inspect" + args + " --hold " + hold);
    EXPECT_EQ(r.status, status) << hold;
    EXPECT_THAT(r.err, HasSubstr(message));
  }
}

TEST(CliLocal, HelpDocumentsHeldJoints) {
  const CliRun r = run("local inspect --help");
  EXPECT_EQ(r.status, 0);
  EXPECT_THAT(r.out, HasSubstr("--hold VALUE (repeatable)\n      JOINT=VALUE: hold a joint off "
                               "the base-to-tip path (finger, head, linkage) at VALUE (rad, m) "
                               "instead of 0; its links are merged into the chain"));
}

TEST(CliLocal, VelocityLimitsAreNeededOnlyWhereUsed) {
  const std::string urdf = write_urdf("iiwa_no_velocity", iiwa_like("", "", "0"));
  const std::string q = " --q 0.1,0.2,0.3,0.4,0.5,0.6,0.7";
  CliRun r = run("local inspect --urdf " + urdf + q + " --u 1,0,0");
  EXPECT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(r.err, "");
  r = run("local query --urdf " + urdf + q + " --u 1,0,0");
  EXPECT_EQ(r.status, 1);
  EXPECT_THAT(r.err, HasSubstr("invalid input: velocity limits are needed here, but 1 joint has "
                               "none: 'iiwa_joint_2' (<limit velocity=\"0\">); give one per "
                               "joint with --velocity-limit JOINT=V"));
  r = run("local query --urdf " + urdf + q +
          " --u 1,0,0 --velocity-limit iiwa_joint_2=1.71 --json");
  EXPECT_EQ(r.status, 0) << r.err;
  // The override gives what the limit in the URDF gives.
  const CliRun given = run("local query --urdf " + write_urdf("iiwa_velocity", iiwa_like()) + q +
                           " --u 1,0,0 --json");
  EXPECT_EQ(r.out, given.out);
}

TEST(CliLocal, MillimetreModelIsWarnedAbout) {
  std::string text = iiwa_like();
  for (std::size_t at = 0; (at = text.find("xyz='0 0 0.17'", at)) != std::string::npos;) {
    text.replace(at, 14, "xyz='0 0 170'");
  }
  const CliRun r =
      run("local inspect --urdf " + write_urdf("iiwa_mm", text) + " --q 0,0,0,0,0,0,0");
  EXPECT_EQ(r.status, 0) << r.err;
  EXPECT_THAT(r.err, HasSubstr("warning: the tip is "));
  EXPECT_THAT(r.err, HasSubstr(" m from the base at the zero configuration, more than 20 m: are "
                               "the URDF's lengths in millimetres?"));
}

TEST(CliLocal, FloatingRootSuggestsTheBase) {
  const std::string urdf =
      write_urdf("iiwa_floating",
                 iiwa_like("",
                           "<link name='world'/><joint name='world_joint' type='floating'><parent "
                           "link='world'/><child link='iiwa_link_0'/></joint>"));
  CliRun r = run("local inspect --urdf " + urdf + " --q 0,0,0,0,0,0,0");
  EXPECT_EQ(r.status, 1);
  EXPECT_THAT(r.err, HasSubstr("joint 'world_joint' is floating; only revolute, continuous, "
                               "prismatic and fixed joints are supported on the path from base "
                               "to tip; to use the chain it carries, start there with --base "
                               "iiwa_link_0"));
  r = run("local inspect --urdf " + urdf + " --base iiwa_link_0 --q 0,0,0,0,0,0,0");
  EXPECT_EQ(r.status, 0) << r.err;
}

}  // namespace

// A directory (or a missing file) given for a file flag is named with the flag, in every
// command, and a command that fails leaves no new database file behind.
TEST(CliLocalFiles, EveryFileFlagNamesTheFlagAndAFailureLeavesNoNewDatabase) {
  const std::string dir = ::testing::TempDir();
  const std::string db = dir + "cli_files_" + std::to_string(getpid()) + ".db";
  const std::string q = " --q 0,0,0,0,0,0 --u 1,0,0";
  for (const std::string& command : std::vector<std::string>{
           "local inspect --q 0", "local query --q 0 --u 1,0,0",
           "local minimize-mass --q 0 --u 1,0,0", "local build-map --samples 100 --db " + db}) {
    const CliRun r = run(command + " --urdf " + dir);
    EXPECT_EQ(r.status, 2) << command;
    const std::string name = command.substr(6, command.find(' ', 6) - 6);
    EXPECT_EQ(r.err, "safetymap local " + name + ": --urdf: cannot read '" + dir +
                         "': it is a directory\n");
  }
  EXPECT_FALSE(exists(db));
  CliRun r = run("local inspect --robot puma560 --armature-file " + dir + q);
  EXPECT_EQ(r.err, "safetymap local inspect: --armature-file: cannot read '" + dir +
                       "': it is a directory\n");
  r = run("local check-trajectory --robot ur5e --region chest --trajectory " + dir);
  EXPECT_EQ(r.status, 2);
  EXPECT_EQ(r.err, "safetymap local check-trajectory: --trajectory: cannot read '" + dir +
                       "': it is a directory\n");
  r = run("local inspect --robot puma560 --q-file " + dir);
  EXPECT_THAT(r.err, EndsWith("\nsafetymap local inspect: --q-file: cannot read '" + dir +
                              "': it is a directory\n"));
  // A failure after the database was opened: the new file goes, an existing one stays.
  r = run("local build-map --robot puma560 --samples 100 --tip nosuch --db " + db);
  EXPECT_EQ(r.status, 1);
  EXPECT_THAT(r.err, HasSubstr("tip link 'nosuch' is not in the URDF"));
  EXPECT_FALSE(exists(db));
  EXPECT_FALSE(exists(db + "-wal"));
  r = run("local build-map --robot puma560 --samples 100 --no-progress --db " + db);
  ASSERT_EQ(r.status, 0) << r.err;
  r = run("local build-map --robot puma560 --samples 100 --tip nosuch --db " + db);
  EXPECT_EQ(r.status, 1);
  EXPECT_TRUE(exists(db));
  std::remove(db.c_str());
}

// --name names the robot in --db: one URDF with two tips (or two files of one stem) share it.
TEST(CliLocalFiles, BuildMapNameNamesTheRobot) {
  const std::string db = ::testing::TempDir() + "cli_name_" + std::to_string(getpid()) + ".db";
  const std::string build =
      "local build-map --robot puma560 --samples 200 --no-progress --db " + db;
  CliRun r = run(build + " --name cell7");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_THAT(r.err, HasSubstr("of robot 'cell7': 200 samples"));
  r = run(build + " --name cell7_link3 --tip link3");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_THAT(r.err, HasSubstr("of robot 'cell7_link3': 200 samples"));
  // The same content under a third name is the stored robot, which now also answers to it:
  // the map is its map, found, not built again.
  r = run(build + " --name cell8");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_THAT(r.err, StartsWith("robot 1 'cell7' now also answers to 'cell8': the same URDF, "
                                "chain and overrides are one robot, and its maps are shared\n"));
  EXPECT_THAT(r.err, HasSubstr("\nmap 1 of robot 'cell7': 200 samples"));
  EXPECT_THAT(r.err, HasSubstr("(already stored)"));
  r = run(build + " --name cell8");  // a second time: the name is there already
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_THAT(r.err, HasSubstr("map 1 of robot 'cell7': 200 samples"));
  std::remove(db.c_str());
}

// Prismatic ranges beyond the 1 km cap are refused (Fetch's virtual base joints), and the chain
// they carry is reachable with --base.
TEST(CliLocalModels, VirtualBaseJointIsRefusedNamingTheBaseFlag) {
  const std::string urdf = kFixtures + "virtual_base.urdf";
  CliRun r = run("local inspect --urdf " + urdf + " --q 0,0,0,0");
  EXPECT_EQ(r.status, 1);
  EXPECT_EQ(r.err,
            "safetymap local inspect: invalid input: joint 'virtual_x': prismatic range [-999999, "
            "999999] m goes beyond 1000 m, which no arm moves (a virtual base joint?); to use the "
            "chain it carries, start there with --base virtual_x_link (base_link = "
            "'virtual_x_link' over the API)\n");
  r = run("local inspect --urdf " + urdf + " --base base_link --q 0.1,0.2 --json");
  EXPECT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(r.err, "");
}

// Prismatic travel no arm has (a gantry in millimetres) is warned of, with the joints named.
TEST(CliLocalModels, PrismaticTravelBeyondAnyArmIsWarned) {
  const std::string path = ::testing::TempDir() + "long_rail_" + std::to_string(getpid()) + ".urdf";
  std::ofstream(path)
      << "<robot name='rail'><link name='b'/><joint name='rail' type='prismatic'><parent "
         "link='b'/><child link='l1'/><axis xyz='1 0 0'/><limit lower='0' upper='25.5' effort='1' "
         "velocity='1'/></joint><link name='l1'><inertial><mass value='1'/><inertia ixx='0.01' "
         "ixy='0' ixz='0' iyy='0.01' iyz='0' izz='0.01'/></inertial></link></robot>";
  const CliRun r = run("local inspect --urdf " + path + " --q 1 --json");
  EXPECT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(
      r.err,
      "warning: the prismatic joints 'rail' move the tip up to 25.5 m over their ranges, more "
      "than 20 m, which no arm reaches: are their limits in millimetres, or is one a "
      "virtual joint (start the chain below it with --base)?\n");
  std::remove(path.c_str());
}

std::string fixture_text(const std::string& name) {
  std::ifstream file(kFixtures + name);
  return {std::istreambuf_iterator<char>(file), {}};
}

// ROS-Industrial's fixed `base` frame beside the arm cannot be the tip; a real choice names --tip.
TEST(CliLocalModels, TipChoiceSkipsStaticLeavesAndNamesTheTipFlag) {
  CliRun r = run("local inspect --urdf " + kFixtures + "static_base_leaf.urdf --q 0.1,0.2 --json");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(r.err, "");
  r = run("local inspect --urdf " + kFixtures + "mimic_finger.urdf --q 0.1,0.2,0.02");
  EXPECT_EQ(r.status, 1);
  EXPECT_EQ(r.err,
            "safetymap local inspect: invalid input: the URDF has 2 leaf links that a joint moves "
            "below base 'base_link'; choose the tip with --tip LINK (tip_link over the API) "
            "among: 'left_finger_link', 'right_finger_link'\n");
}

TEST(CliLocalModels, XacroIsRecognisedWithTheCommandToRun) {
  CliRun r = run("local inspect --urdf " + kFixtures + "xacro_arm.urdf.xacro --q 0");
  EXPECT_EQ(r.status, 1);
  EXPECT_EQ(r.err,
            "safetymap local inspect: invalid input: the URDF is a xacro file (a <xacro:...> "
            "element at byte 310): run `xacro FILE > robot.urdf` first and give robot.urdf "
            "(xacro expands the macros, properties and ${...} expressions into a URDF)\n");
  // Without a <xacro:> element, a ${...} expression the parser cannot read says the same.
  const std::string path = ::testing::TempDir() + "expr_" + std::to_string(getpid()) + ".urdf";
  std::string text = fixture_text("xacro_arm.urdf.xacro");
  text.erase(text.find("  <xacro:property"),
             text.find("<link name=\"base_link\"/>") - text.find("  <xacro:property"));
  std::ofstream(path) << text;
  r = run("local inspect --urdf " + path + " --q 0");
  EXPECT_EQ(r.status, 1);
  EXPECT_EQ(r.err,
            "safetymap local inspect: invalid input: the URDF could not be parsed, and it looks "
            "like a xacro file ('xmlns:xacro' at byte " +
                std::to_string(text.find("xmlns:xacro")) +
                "): run `xacro FILE > robot.urdf` first and give robot.urdf (xacro expands the "
                "macros, properties and ${...} expressions into a URDF); the parser said: lower "
                "value (${-j1_lim}) is not a valid float; Could not parse limit element for joint "
                "[joint_1]; joint xml is not initialized correctly\n");
  std::remove(path.c_str());
}

// No inertials: a load-time warning naming the file, the joints and the armature flag; inspect
// still prints the pose and the Jacobian.
TEST(CliLocalModels, NoInertialsWarnAtLoadAndInspectStillAnswers) {
  const std::string urdf = kFixtures + "no_inertials.urdf";
  const std::string warning =
      "warning: '" + urdf +
      "' (robot 'no_inertials'): joints 'J1', 'J2', 'J3' move no inertia (no link they carry "
      "has an <inertial>), so the mass matrix is singular and reflected masses, velocities and "
      "maps cannot be computed; give each a rotor inertia with --armature JOINT=VALUE or "
      "--armature-file (armature_kgm2 of the API's joint overrides), or add the links' "
      "<inertial> elements\n";
  CliRun r = run("local inspect --urdf " + urdf + " --q 0.1,0.2,0.3 --u 1,0,0 --json");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(r.err, warning);
  EXPECT_THAT(r.out, HasSubstr("\"tip_position_m\":["));
  EXPECT_THAT(r.out, HasSubstr("\"jacobian\":[["));
  EXPECT_THAT(r.out, HasSubstr("\"not_applicable\":\"the mass matrix of 'no_inertials' is not "
                               "positive definite at this configuration"));
  EXPECT_THAT(r.out, Not(HasSubstr("reflected_mass_kg")));
  r = run("local inspect --urdf " + urdf + " --q 0.1,0.2,0.3 --u 1,0,0");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_THAT(r.out, StartsWith("tip position (m): "));
  EXPECT_THAT(r.out, HasSubstr("\njacobian:\n"));
  EXPECT_THAT(r.out, HasSubstr("\nreflected mass: not applicable: the mass matrix of"));
  // The armature the warning names fixes it: no warning, a reflected mass.
  r = run("local inspect --urdf " + urdf +
          " --armature J1=0.1 --armature J2=0.1 --armature J3=0.1 --q 0.1,0.2,0.3 --u 1,0,0");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(r.err, "");
  EXPECT_THAT(r.out, HasSubstr("reflected mass (kg): "));
}

// A <limit> without velocity: the message of velocity="0", and --velocity-limit rescues it.
TEST(CliLocalModels, LimitWithoutVelocityTakesTheOverride) {
  const std::string query =
      "local query --urdf " + kFixtures + "limit_without_velocity.urdf --q 0.1,0.2 --u 0,1,0";
  CliRun r = run(query);
  EXPECT_EQ(r.status, 1);
  EXPECT_EQ(r.err,
            "safetymap local query: invalid input: velocity limits are needed here, but 1 joint "
            "has none: 'YAW' (<limit> without velocity); give one per joint with "
            "--velocity-limit JOINT=V (rad/s, m/s if prismatic; velocity_limit_radps of the "
            "API's joint overrides)\n");
  r = run(query + " --velocity-limit YAW=2");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_THAT(r.out, StartsWith("reflected mass at tip (kg): 0.13"));
}

// A mimic finger off the path follows multiplier * leader + offset, and the warning says so.
TEST(CliLocalModels, MimicOffThePathFollowsItsLeader) {
  const CliRun r = run("local inspect --urdf " + kFixtures +
                       "mimic_finger.urdf --tip gripper_link --hold left_finger=0.03 --q 0.1,0.2");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(r.err,
            "warning: bodies off the base-to-tip path are merged rigidly into the chain with "
            "their joints held: joints 'left_finger' = 0.03, 'right_finger' = -0.03; links "
            "'left_finger_link', 'right_finger_link'; --hold JOINT=VALUE sets a held position "
            "(rad, m if prismatic)\n"
            "warning: joint 'right_finger' mimics joint 'left_finger' (multiplier -1, offset 0); "
            "it is held at -0.03 = -1 * 0.03 + 0, following the held 'left_finger' (multiplier * "
            "leader + offset)\n");
}

// Masses in grams (the WX250s and Mico files x1000) show in the radius of gyration.
TEST(CliLocalModels, MassesInGramsAreWarnedByTheRadiusOfGyration) {
  std::string text = fixture_text("mimic_finger.urdf");
  for (const std::string mass : {"0.48", "0.9"}) {
    const std::string from = "mass value=\"" + mass + "\"";
    text.replace(text.find(from), from.size(),
                 "mass value=\"" + std::to_string(static_cast<int>(std::stod(mass) * 1000)) + "\"");
  }
  const std::string path = ::testing::TempDir() + "grams_" + std::to_string(getpid()) + ".urdf";
  std::ofstream(path) << text;
  const CliRun r = run("local inspect --urdf " + path + " --tip gripper_link --q 0,0");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_THAT(r.err, EndsWith("warning: the links the chain moves have a radius of gyration "
                              "sqrt(I/m) of 2.4 mm (their largest principal moments over their "
                              "masses), less than 5 mm: are the URDF's masses in grams?\n"));
  const CliRun kg =
      run("local inspect --urdf " + kFixtures + "mimic_finger.urdf --tip gripper_link --q 0,0");
  EXPECT_THAT(kg.err, Not(HasSubstr("radius of gyration")));
  std::remove(path.c_str());
}

// The shipped PUMA 560's three inertia warnings come with one note saying why they are expected
// (the dashboard shows the same words); a model without such warnings gets no note.
TEST(CliLocalModels, InertiaWarningsComeWithOneNoteOnWhyTheyAreExpected) {
  const CliRun puma = run("local inspect --robot puma560 --q 0,0,0,0,0,0");
  ASSERT_EQ(puma.status, 0) << puma.err;
  EXPECT_EQ(occurrences(puma.err, "physically impossible"), 3u);
  EXPECT_EQ(occurrences(puma.err, "About the inertia warnings"), 1u);
  EXPECT_THAT(puma.err,
              EndsWith("physically impossible; typical of lumped models)\nAbout the inertia "
                       "warnings: these parameters are kept and used "
                       "exactly as given. Inertial parameters identified from measured joint "
                       "torques often break the triangle inequality, and the published PUMA 560 "
                       "set shipped with the service (Corke and Armstrong-Helouvry, ICRA 1994, "
                       "through the Robotics Toolbox model mdl_puma560) does so for two links, so "
                       "these warnings are expected for it. Register with --strict to refuse such "
                       "a model.\n"));
  const CliRun ur5e = run("local inspect --robot ur5e --q 0,0,0,0,0,0");
  ASSERT_EQ(ur5e.status, 0) << ur5e.err;
  EXPECT_THAT(ur5e.err, Not(HasSubstr("About the inertia warnings")));
}

// --strict names every impossible inertia, not only the first.
TEST(CliLocalModels, StrictNamesEveryBadLink) {
  const CliRun r = run("local inspect --robot puma560 --strict --q 0,0,0,0,0,0");
  EXPECT_EQ(r.status, 1);
  EXPECT_EQ(r.err,
            "safetymap local inspect: invalid input: link 'link1': principal moments (0, 0, 0.35) "
            "violate the triangle inequality (physically impossible; typical of lumped models); "
            "link 'link1': mass 0 with a non-zero rotational inertia (principal moments (0, 0, "
            "0.35)) is physically impossible; the inertia is kept as given, without mass; link "
            "'link3': principal moments (0.012499999999999999, 0.066, 0.086) violate the "
            "triangle inequality (physically impossible; typical of lumped models)\n");
}

// check-trajectory --json spells a binding limit as query --json does.
TEST(CliLocal, CheckTrajectoryJsonSpellsEnumsAsQuery) {
  const std::string points = " --region chest --poi tool=0,0,0.15@palm_dominant:2";
  const CliRun trajectory =
      run("local check-trajectory --robot ur5e --trajectory " + std::string(SAFETYMAP_SOURCE_DIR) +
          "/examples/trajectories/ur5e_sweep.csv --resolution 2 --json" + points);
  ASSERT_EQ(trajectory.status, 0) << trajectory.err;
  EXPECT_THAT(trajectory.out, HasSubstr("\"binding\":\"force\""));
  EXPECT_THAT(trajectory.out, Not(HasSubstr("BINDING_LIMIT_")));
  const CliRun query =
      run("local query --robot ur5e --q -0.9,-1.2,1.5,-1,-1.57,0 --u 1,0,0 --json" + points);
  ASSERT_EQ(query.status, 0) << query.err;
  EXPECT_THAT(query.out, HasSubstr("\"binding\":\"force\""));
}
