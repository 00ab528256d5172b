// URDF collision meshes through the real CLI and safetymapd (issue #26): the CLI reads the
// meshes (relative paths, package:// through --package-path), the server stores their hulls
// with the robot, lists them, and refuses whole-arm requests while a mesh is unread.
#include <gmock/gmock.h>

#include <filesystem>
#include <fstream>

#include "server_harness.hpp"
#include "tests/support/cli_run.hpp"
#include "tests/support/mesh_files.hpp"

namespace safetymap::testing {
namespace {

using ::testing::HasSubstr;
using ::testing::Not;

class MeshRpc : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new TempDir();
    server_ = new ServerProcess(*dir_, dir_->file("meshes.db"));
  }
  static void TearDownTestSuite() {
    delete server_;
    delete dir_;
  }
  static std::string write(const std::string& name, const std::string& text) {
    const std::filesystem::path path = dir_->file(name);
    std::filesystem::create_directories(path.parent_path());
    std::ofstream(path, std::ios::binary) << text;
    return path.string();
  }
  std::unique_ptr<pb::SafetyMap::Stub> stub_ = server_->stub();
  static TempDir* dir_;
  static ServerProcess* server_;
};
TempDir* MeshRpc::dir_ = nullptr;
ServerProcess* MeshRpc::server_ = nullptr;

const std::string kInertial =
    "<inertial><mass value='2'/><inertia ixx='0.02' ixy='0' ixz='0' iyy='0.02' iyz='0' "
    "izz='0.02'/></inertial>";

// Two moving links: a (an STL beside the URDF at an origin, then `a_extra`) and b (a COLLADA
// file of package 'demo', then `b_extra`).
std::string arm_urdf(const std::string& a_extra, const std::string& b_extra) {
  return "<robot name='meshy'><link name='base'/><link name='a'>" + kInertial +
         "<collision><origin xyz='0 0 0.15'/><geometry><mesh filename='meshes/a.stl'/>"
         "</geometry></collision>" +
         a_extra + "</link><link name='b'>" + kInertial +
         "<collision><geometry><mesh filename='package://demo/b.dae' scale='2 2 2'/>"
         "</geometry></collision>" +
         b_extra +
         "</link><joint name='j1' type='revolute'><parent link='base'/><child link='a'/>"
         "<axis xyz='0 0 1'/><limit lower='-3' upper='3' effort='10' velocity='2'/></joint>"
         "<joint name='j2' type='revolute'><parent link='a'/><child link='b'/><origin xyz='0 0 "
         "0.3'/><axis xyz='0 1 0'/><limit lower='-3' upper='3' effort='10' velocity='2'/>"
         "</joint></robot>";
}

std::string mesh_collision(const std::string& filename) {
  return "<collision><geometry><mesh filename='" + filename + "'/></geometry></collision>";
}

TEST_F(MeshRpc, RegisteredHullsAreStoredListedAndCheckedLocalEqualsRemote) {
  const std::string urdf = write("arm/arm.urdf", arm_urdf("", ""));
  write("arm/meshes/a.stl",
        ascii_stl(box_triangles(Vec3(-0.05, -0.05, -0.15), Vec3(0.05, 0.05, 0.15))));
  write("pkg/b.dae", collada_cube());
  const std::string packages = " --package-path demo=" + dir_->file("pkg");
  const CliRun registered = run_cli("register --server " + server_->address() + " --urdf " + urdf +
                                    " --name meshy" + packages);
  ASSERT_EQ(registered.status, 0) << registered.err;
  EXPECT_THAT(registered.err, Not(HasSubstr("not read")));

  pb::GetRobotRequest get;
  get.set_robot("meshy");
  pb::GetRobotResponse got;
  ASSERT_TRUE(stub_->GetRobot(context().get(), get, &got).ok());
  const pb::Robot& robot = got.robot();
  ASSERT_EQ(robot.link_shapes_size(), 2);
  EXPECT_EQ(robot.unread_meshes_size(), 0);
  const pb::LinkShape& a = robot.link_shapes(0);
  EXPECT_EQ(a.link(), "a");
  EXPECT_EQ(a.name(), "hull0");
  EXPECT_EQ(a.kind(), "hull");
  EXPECT_EQ(a.source(), "urdf_collision_mesh");
  EXPECT_EQ(a.path(), "meshes/a.stl");
  EXPECT_EQ(a.vertices_m_size(), 8 * 3);
  EXPECT_EQ(a.mesh_hull_vertices(), 8);
  EXPECT_EQ(a.origin_m().z(), 0.15);
  const pb::LinkShape& b = robot.link_shapes(1);
  EXPECT_EQ(b.path(), "package://demo/b.dae");
  // The COLLADA cube: 0.1 m in millimetres, at z 0.2, scaled by 2 (single precision).
  double z_max = 0.0;
  for (int k = 2; k < b.vertices_m_size(); k += 3) z_max = std::max(z_max, b.vertices_m(k));
  EXPECT_NEAR(z_max, 0.5, 1e-6);

  const CliRun listed = run_cli("robots --server " + server_->address() + " --robot meshy");
  ASSERT_EQ(listed.status, 0) << listed.err;
  EXPECT_THAT(listed.out, HasSubstr("meshes/a.stl: 8 of 8 hull vertices, grows 0 m, volume x1"));

  const std::string query = " --q 0.2,0.4 --u 1,0,0 --region chest --qd 0.5,-0.8 --json";
  const CliRun remote = run_cli("query --server " + server_->address() + " --robot meshy" + query);
  const CliRun local = run_cli("local query --urdf " + urdf + packages + query);
  ASSERT_EQ(remote.status, 0) << remote.err;
  ASSERT_EQ(local.status, 0) << local.err;
  EXPECT_EQ(local.out, remote.out);
  EXPECT_THAT(remote.out, HasSubstr("{\"link\":\"a\",\"point\":\"hull0.v5\""));
  EXPECT_THAT(remote.out, HasSubstr("{\"link\":\"b\",\"point\":\"hull0.v7\""));

  // The same files again: the same robot (the hulls are part of its content).
  const CliRun again = run_cli("register --server " + server_->address() + " --urdf " + urdf +
                               " --name meshy_again" + packages);
  ASSERT_EQ(again.status, 0) << again.err;
  EXPECT_THAT(again.out, HasSubstr("now also answers to 'meshy_again'"));
}

TEST_F(MeshRpc, UnreadMeshesAreWarnedStoredAndRefuseWholeArmRequests) {
  const std::string urdf = write("bad/arm.urdf", arm_urdf(mesh_collision("meshes/broken.stl"),
                                                          mesh_collision("meshes/missing.stl")));
  write("bad/meshes/a.stl",
        ascii_stl(box_triangles(Vec3(-0.05, -0.05, -0.15), Vec3(0.05, 0.05, 0.15))));
  write("bad/meshes/broken.stl", "\x01\x02 not a mesh");
  const std::string dir = dir_->file("bad");
  const std::string register_bad =
      "register --server " + server_->address() + " --urdf " + urdf + " --name meshy_bad";

  // No --package-path demo=DIR: the COLLADA file is not found either.
  const std::string unknown_package =
      "link 'b': collision 0 mesh 'package://demo/b.dae' is not read: package 'demo' is not "
      "known: give --package-path demo=DIR, DIR the package's directory; the link has no shape "
      "from it, so whole-arm requests (QueryPoint with joint velocities, CheckTrajectory, "
      "StreamSpeedLimit) are refused until the mesh is read or the link has a capsule "
      "(--link-capsule b=RADIUS); --require-shapes makes an unread mesh an error at "
      "registration";
  const std::string missing =
      "link 'b': collision 1 mesh 'meshes/missing.stl' is not read: no "
      "such file '" +
      dir +
      "/meshes/missing.stl' (a relative path is from the URDF's "
      "directory); the link has no shape from it";
  const std::string broken =
      "link 'a': collision 1 mesh 'meshes/broken.stl' is not read: "
      "assimp cannot read '" +
      dir + "/meshes/broken.stl': ";
  const CliRun strict = run_cli(register_bad + " --require-shapes");
  EXPECT_NE(strict.status, 0);
  EXPECT_THAT(strict.err, HasSubstr("--require-shapes: 3 meshes are not read\n  " + broken));
  EXPECT_THAT(strict.err, HasSubstr("\n  " + unknown_package + "\n"));
  EXPECT_THAT(strict.err, HasSubstr("\n  " + missing));
  pb::GetRobotRequest get;
  get.set_robot("meshy_bad");
  pb::GetRobotResponse got;
  EXPECT_EQ(stub_->GetRobot(context().get(), get, &got).error_code(),
            grpc::StatusCode::NOT_FOUND);  // --require-shapes registered nothing

  const CliRun registered = run_cli(register_bad);
  ASSERT_EQ(registered.status, 0) << registered.err;
  EXPECT_THAT(registered.err, HasSubstr(broken));
  EXPECT_THAT(registered.err, HasSubstr(unknown_package));
  EXPECT_THAT(registered.err, HasSubstr(missing));
  ASSERT_TRUE(stub_->GetRobot(context().get(), get, &got).ok());
  ASSERT_EQ(got.robot().unread_meshes_size(), 3);
  EXPECT_EQ(got.robot().unread_meshes(1).reason(),
            "package 'demo' is not known: give --package-path demo=DIR, DIR the package's "
            "directory");
  ASSERT_EQ(got.robot().link_shapes_size(), 1);  // a's STL only
  const CliRun listed = run_cli("robots --server " + server_->address() + " --robot meshy_bad");
  ASSERT_EQ(listed.status, 0) << listed.err;
  EXPECT_THAT(listed.out, HasSubstr("unread mesh: " + unknown_package + "\n"));

  // Every whole-arm request is refused with the same words; a tip query is not.
  const CliRun query = run_cli("query --server " + server_->address() +
                               " --robot meshy_bad --q 0.2,0.4 --u 1,0,0 --region chest");
  EXPECT_EQ(query.status, 0) << query.err;
  const CliRun whole_arm = run_cli("query --server " + server_->address() +
                                   " --robot meshy_bad --q 0.2,0.4 --u 1,0,0 --region chest "
                                   "--qd 0.5,-0.8");
  EXPECT_NE(whole_arm.status, 0);
  EXPECT_THAT(whole_arm.err, HasSubstr("FAILED_PRECONDITION"));
  EXPECT_THAT(whole_arm.err, HasSubstr(broken));
  const std::string csv = write("bad/path.csv", "t,q1,q2\n0,0,0\n1,0.5,0.5\n");
  const CliRun trajectory =
      run_cli("check-trajectory --server " + server_->address() + " --robot meshy_bad" +
              " --trajectory " + csv + " --region chest");
  EXPECT_NE(trajectory.status, 0);
  EXPECT_THAT(trajectory.err, HasSubstr(broken));

  // A capsule in place of each link's unread mesh lets them through (the package's directory
  // exists, its mesh does not).
  std::filesystem::create_directories(dir_->file("pkg"));
  const CliRun capsules =
      run_cli(register_bad + "_capsules --package-path demo=" + dir_->file("pkg") +
              " --link-capsule a=0.06 --link-capsule b=0.05,0,0,0,0,0,0.2");
  ASSERT_EQ(capsules.status, 0) << capsules.err;
  const CliRun covered = run_cli("query --server " + server_->address() +
                                 " --robot meshy_bad_capsules --q 0.2,0.4 --u 1,0,0 --region "
                                 "chest --qd 0.5,-0.8 --json");
  ASSERT_EQ(covered.status, 0) << covered.err;
  EXPECT_THAT(covered.out, HasSubstr("\"point\":\"capsule0.end1\""));
}

TEST_F(MeshRpc, MaxHullVerticesIsBoundedAndTheGrowthIsReported) {
  // A 24-sided prism: 48 hull vertices, 8 kept.
  std::string obj;
  for (int k = 0; k < 24; ++k) {
    const double angle = 2 * 3.14159265358979 * k / 24;
    for (const double z : {0.0, 0.2}) {
      obj += "v " + std::to_string(0.05 * std::cos(angle)) + " " +
             std::to_string(0.05 * std::sin(angle)) + " " + std::to_string(z) + "\n";
    }
  }
  for (int k = 0; k < 24; ++k) {
    const int a = 2 * k + 1, b = 2 * ((k + 1) % 24) + 1;
    obj += "f " + std::to_string(a) + " " + std::to_string(b) + " " + std::to_string(a + 1) +
           "\nf " + std::to_string(b) + " " + std::to_string(b + 1) + " " + std::to_string(a + 1) +
           "\n";
  }
  write("prism/meshes/a.stl",
        ascii_stl(box_triangles(Vec3(-0.05, -0.05, -0.15), Vec3(0.05, 0.05, 0.15))));
  std::string text = arm_urdf("", "");
  text.replace(text.find("package://demo/b.dae"), 20, "prism.obj");
  const std::string prism_urdf = write("prism/prism.urdf", text);
  write("prism/prism.obj", obj);
  const std::string inspect = "local inspect --urdf " + prism_urdf + " --q 0,0";
  const CliRun kept = run_cli(inspect + " --max-hull-vertices 8");
  ASSERT_EQ(kept.status, 0) << kept.err;
  EXPECT_THAT(kept.err, HasSubstr("link 'b': collision 0: the convex hull of mesh 'prism.obj' "
                                  "has 48 vertices, 8 kept (--max-hull-vertices): the kept hull "
                                  "contains the mesh and reaches at most "));
  EXPECT_THAT(kept.out, HasSubstr("prism.obj: 8 of 48 hull vertices, grows "));
  for (const std::string bad : {"0", "-3", "3", "257", "1e9"}) {
    const CliRun refused = run_cli(inspect + " --max-hull-vertices " + bad);
    EXPECT_NE(refused.status, 0);
    EXPECT_THAT(refused.err, HasSubstr("--max-hull-vertices: '" + bad + "' is "));
    EXPECT_THAT(refused.err, HasSubstr("it must be an integer from 4 to 256"));
  }
  const CliRun no_dir = run_cli(inspect + " --package-path demo=" + dir_->file("nowhere"));
  EXPECT_NE(no_dir.status, 0);
  EXPECT_THAT(no_dir.err, HasSubstr("--package-path: 'demo=" + dir_->file("nowhere") + "': '" +
                                    dir_->file("nowhere") + "' is not a directory"));
}

}  // namespace
}  // namespace safetymap::testing
