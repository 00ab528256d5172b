// The whole arm through the real safetymapd and CLI (issue #26): link shapes stored with the
// robot and listed by GetRobot, QueryPoint with joint velocities, and bad input named.
#include <gmock/gmock.h>

#include <fstream>
#include <sstream>

#include "server_harness.hpp"
#include "tests/support/cli_run.hpp"

namespace safetymap::testing {
namespace {

using ::testing::HasSubstr;

const std::string kIiwa =
    std::string(SAFETYMAP_SOURCE_DIR) + "/tests/fixtures/iiwa14_primitive_collision.urdf";

std::string file_text(const std::string& path) {
  std::ifstream in(path);
  std::stringstream text;
  text << in.rdbuf();
  return text.str();
}

class WholeArmRpc : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new TempDir();
    server_ = new ServerProcess(*dir_, dir_->file("whole_arm.db"));
  }
  static void TearDownTestSuite() {
    delete server_;
    delete dir_;
  }
  std::unique_ptr<pb::SafetyMap::Stub> stub_ = server_->stub();
  static TempDir* dir_;
  static ServerProcess* server_;
};
TempDir* WholeArmRpc::dir_ = nullptr;
ServerProcess* WholeArmRpc::server_ = nullptr;

void expect_status(const grpc::Status& status, grpc::StatusCode code, const std::string& text) {
  EXPECT_EQ(status.error_code(), code) << status.error_message();
  EXPECT_EQ(status.error_message(), text);
}

pb::RegisterRobotRequest iiwa_request(const std::string& name) {
  pb::RegisterRobotRequest request;
  request.set_name(name);
  request.set_urdf(file_text(kIiwa));
  return request;
}

TEST_F(WholeArmRpc, ShapesAreStoredWithTheRobotAndListedWithTheirSource) {
  pb::RegisterRobotRequest request = iiwa_request("iiwa_shapes");
  pb::LinkCapsule* capsule = request.add_link_capsules();
  capsule->set_link("iiwa_link_6");
  capsule->set_radius_m(0.06);
  for (const double v : {0.0, 0.0, 0.0, 0.0, 0.081, 0.0}) capsule->add_segment_m(v);
  pb::LinkRegions* regions = request.add_link_regions();
  regions->set_link("iiwa_link_2");
  regions->add_regions("chest");
  pb::RegisterRobotResponse first, again, plain;
  ASSERT_TRUE(stub_->RegisterRobot(context().get(), request, &first).ok());
  const pb::Robot& robot = first.robot();
  // The public URDF's five cylinders (link 0 does not move: none there), then the capsule.
  ASSERT_EQ(robot.link_shapes_size(), 6);
  const pb::LinkShape& cylinder = robot.link_shapes(1);
  EXPECT_EQ(cylinder.link(), "iiwa_link_2");
  EXPECT_EQ(cylinder.name(), "cylinder0");
  EXPECT_EQ(cylinder.kind(), "cylinder");
  EXPECT_EQ(cylinder.source(), "urdf_collision");
  EXPECT_EQ(cylinder.radius_m(), 0.101);
  EXPECT_EQ(cylinder.length_m(), 0.29);
  EXPECT_EQ(cylinder.origin_m().y(), 0.056);
  EXPECT_NEAR(cylinder.origin_rpy_rad().x(), 1.570796326794897, 1e-15);
  const pb::LinkShape& shape = robot.link_shapes(5);
  EXPECT_EQ(shape.link(), "iiwa_link_6");
  EXPECT_EQ(shape.kind(), "capsule");
  EXPECT_EQ(shape.source(), "link_capsule");
  EXPECT_EQ(shape.segment_m(4), 0.081);
  ASSERT_EQ(robot.link_regions_size(), 1);
  EXPECT_EQ(robot.link_regions(0).regions(0), "chest");
  ASSERT_EQ(robot.link_capsules_size(), 1);
  EXPECT_THAT(robot.warnings(),
              ::testing::Contains(HasSubstr("link 'iiwa_link_7': collision 0 mesh "
                                            "'meshes/collision/link_7.obj' is not read")));
  ASSERT_EQ(robot.unread_meshes_size(), 2);
  // The same content again: the same robot; without the link options: another content.
  ASSERT_TRUE(stub_->RegisterRobot(context().get(), request, &again).ok());
  EXPECT_EQ(again.robot().id(), robot.id());
  pb::RegisterRobotRequest bare = iiwa_request("iiwa_bare");
  ASSERT_TRUE(stub_->RegisterRobot(context().get(), bare, &plain).ok());
  EXPECT_NE(plain.robot().content_hash(), robot.content_hash());
  EXPECT_EQ(plain.robot().link_shapes_size(), 5);

  // GetRobot (a new lookup from the store) lists them too, and so does the CLI.
  pb::GetRobotRequest get;
  get.set_robot("iiwa_shapes");
  pb::GetRobotResponse got;
  ASSERT_TRUE(stub_->GetRobot(context().get(), get, &got).ok());
  EXPECT_EQ(got.robot().link_shapes_size(), 6);
  const CliRun listed = run_cli("robots --server " + server_->address() + " --robot iiwa_shapes");
  ASSERT_EQ(listed.status, 0) << listed.err;
  EXPECT_THAT(listed.out, HasSubstr("iiwa_link_6  capsule0   capsule   link_capsule    0.06"));
  EXPECT_THAT(listed.out,
              HasSubstr("iiwa_link_2  cylinder0  cylinder  urdf_collision  0.101,0.29"));
}

TEST_F(WholeArmRpc, BadLinkOptionsNameTheLinkAndTheField) {
  const auto refused = [&](const std::function<void(pb::RegisterRobotRequest&)>& edit) {
    pb::RegisterRobotRequest request = iiwa_request("iiwa_bad");
    edit(request);
    pb::RegisterRobotResponse response;
    return stub_->RegisterRobot(context().get(), request, &response);
  };
  expect_status(refused([](pb::RegisterRobotRequest& r) {
                  pb::LinkCapsule* c = r.add_link_capsules();
                  c->set_link("forearm");
                  c->set_radius_m(0.05);
                }),
                grpc::StatusCode::INVALID_ARGUMENT,
                "link_capsules[0]: link 'forearm': the URDF has no such link; links that move: "
                "'iiwa_link_1', 'iiwa_link_2', 'iiwa_link_3', 'iiwa_link_4', 'iiwa_link_5', "
                "'iiwa_link_6', 'iiwa_link_7', 'iiwa_link_ee'");
  expect_status(refused([](pb::RegisterRobotRequest& r) {
                  pb::LinkCapsule* c = r.add_link_capsules();
                  c->set_link("iiwa_link_3");
                  c->set_radius_m(-0.05);
                }),
                grpc::StatusCode::INVALID_ARGUMENT,
                "link_capsules[0]: link 'iiwa_link_3': radius = -0.05 must be finite, "
                "non-negative and at most 1e+03 m");
  const grpc::Status still = refused([](pb::RegisterRobotRequest& r) {
    pb::LinkCapsule* c = r.add_link_capsules();
    c->set_link("iiwa_link_0");
    c->set_radius_m(0.05);
  });
  EXPECT_EQ(still.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(still.error_message(),
              HasSubstr("link_capsules[0]: link 'iiwa_link_0' does not move (it is fixed to the "
                        "base 'base' before the first movable joint"));
  expect_status(refused([](pb::RegisterRobotRequest& r) {
                  pb::LinkCapsule* c = r.add_link_capsules();
                  c->set_link("iiwa_link_3");
                  c->set_radius_m(0.05);
                  c->add_segment_m(0.1);
                }),
                grpc::StatusCode::INVALID_ARGUMENT,
                "link_capsules[0].segment_m: link 'iiwa_link_3': 1 numbers; give 6 (x1 y1 z1 x2 "
                "y2 z2, link frame) or none");
  const grpc::Status region = refused([](pb::RegisterRobotRequest& r) {
    pb::LinkRegions* l = r.add_link_regions();
    l->set_link("iiwa_link_3");
    l->add_regions("elbow");
  });
  EXPECT_EQ(region.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(region.error_message(),
              HasSubstr("link_regions['iiwa_link_3']: region: unknown body region 'elbow'"));
  // Through the CLI: a malformed flag is a usage error naming it.
  const CliRun malformed = run_cli("register --server " + server_->address() + " --urdf " + kIiwa +
                                   " --name iiwa_cli --link-capsule iiwa_link_3=0.1,2");
  EXPECT_NE(malformed.status, 0);
  EXPECT_THAT(malformed.err, HasSubstr("--link-capsule: 'iiwa_link_3=0.1,2' has 2 numbers; give "
                                       "RADIUS or RADIUS,x1,y1,z1,x2,y2,z2"));
}

TEST_F(WholeArmRpc, QueryWithJointVelocitiesListsEveryLinkPointLocalEqualsRemote) {
  const std::string options =
      " --link-capsule iiwa_link_6=0.06,0,0,0,0,0.081,0 --link-capsule iiwa_link_7=0.05"
      " --link-region iiwa_link_2=chest";
  const CliRun registered = run_cli("register --server " + server_->address() + " --urdf " + kIiwa +
                                    " --name iiwa_query" + options);
  ASSERT_EQ(registered.status, 0) << registered.err;
  const std::string q =
      " --u 1,0,0 --region hand_fingers --qd 0.5,-0.4,0.3,0.6,-0.2,0.4,0.1"
      " --payload-mass 2 --payload-com 0,0,0.05 --json";
  for (const std::string configuration :
       {" --q 0,0.4,0,-0.8,0,0.5,0", " --q 0.3,-0.2,0.5,1,0,-0.4,1"}) {
    const CliRun local = run_cli("local query --urdf " + kIiwa + options + configuration + q);
    const CliRun remote =
        run_cli("query --server " + server_->address() + " --robot iiwa_query" + configuration + q);
    ASSERT_EQ(local.status, 0) << local.err;
    ASSERT_EQ(remote.status, 0) << remote.err;
    EXPECT_EQ(local.out, remote.out);
    EXPECT_THAT(remote.out, HasSubstr("\"links\":[{\"link\":\"iiwa_link_1\",\"point\":"
                                      "\"cylinder0.rim0_p0\""));
    EXPECT_THAT(remote.out, HasSubstr("\"point\":\"capsule0.end1\""));
    EXPECT_THAT(remote.out, HasSubstr("\"limiting\":{\"link\":"));
    EXPECT_THAT(remote.out, HasSubstr("\"region\":\"chest\""));
  }
  // A per-request region for a link replaces the robot's; a link without shapes is refused.
  const CliRun replaced = run_cli("query --server " + server_->address() +
                                  " --robot iiwa_query --q 0,0.4,0,-0.8,0,0.5,0" + q +
                                  " --link-region iiwa_link_2=abdomen");
  ASSERT_EQ(replaced.status, 0) << replaced.err;
  EXPECT_THAT(replaced.out, HasSubstr("\"region\":\"abdomen\""));
  EXPECT_THAT(replaced.out, ::testing::Not(HasSubstr("\"region\":\"chest\"")));
  const CliRun unknown = run_cli("query --server " + server_->address() +
                                 " --robot iiwa_query --q 0,0.4,0,-0.8,0,0.5,0" + q +
                                 " --link-region iiwa_link_ee=chest");
  EXPECT_NE(unknown.status, 0);
  EXPECT_THAT(unknown.err, HasSubstr("link_regions['iiwa_link_ee']: link 'iiwa_link_ee' has no "
                                     "shape of the robot; links with shapes: 'iiwa_link_1'"));
  const CliRun short_qd = run_cli("query --server " + server_->address() +
                                  " --robot iiwa_query --q 0,0.4,0,-0.8,0,0.5,0 --u 1,0,0"
                                  " --region chest --qd 1,2");
  EXPECT_NE(short_qd.status, 0);
  EXPECT_THAT(short_qd.err,
              HasSubstr("joint_velocities_radps has 2 values but the robot has 7 joints"));
}

TEST_F(WholeArmRpc, CheckTrajectoryComparesEveryLinkPointLocalEqualsRemote) {
  const std::string options =
      " --link-capsule iiwa_link_6=0.06,0,0,0,0,0.081,0 --link-capsule iiwa_link_7=0.05"
      " --link-region iiwa_link_2=chest";
  const CliRun registered = run_cli("register --server " + server_->address() + " --urdf " + kIiwa +
                                    " --name iiwa_path" + options);
  ASSERT_EQ(registered.status, 0) << registered.err;
  const std::string csv = dir_->file("iiwa_path.csv");
  std::ofstream(csv) << "t,q1,q2,q3,q4,q5,q6,q7\n"
                        "0,0,0.3,0,-0.8,0,0.5,0\n"
                        "0.5,0.6,0.6,0.3,-1.1,0.4,0.2,0.5\n"
                        "1,1.2,0.9,0.5,-1.4,0.8,-0.2,1\n";
  const std::string flags = " --trajectory " + csv + " --region hand_fingers --resolution 2";
  for (const std::string& timing : {std::string(), std::string(" --time-optimal --grid 100 "
                                                               "--acceleration-limits "
                                                               "8,8,8,8,8,8,8")}) {
    SCOPED_TRACE(timing);
    const CliRun local =
        run_cli("local check-trajectory --urdf " + kIiwa + options + flags + timing + " --json");
    const CliRun remote = run_cli("check-trajectory --server " + server_->address() +
                                  " --robot iiwa_path" + flags + timing + " --json");
    ASSERT_EQ(local.status, 0) << local.err;
    ASSERT_EQ(remote.status, 0) << remote.err;
    EXPECT_EQ(local.out, remote.out);
    EXPECT_THAT(remote.out, HasSubstr("\"name\":\"iiwa_link_6:capsule0.end1\""));
    EXPECT_THAT(remote.out, HasSubstr("\"name\":\"iiwa_link_1:cylinder0.rim0_p0\""));
  }
}

}  // namespace
}  // namespace safetymap::testing
