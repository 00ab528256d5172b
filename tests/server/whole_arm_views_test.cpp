// The whole arm's views through the real safetymapd and CLI (issue #26): the trajectory plots'
// panels per limiting link, StreamSpeedLimit's scaling over the links' points, and a second
// public URDF's collision primitives.
#include <gmock/gmock.h>

#include <cmath>
#include <fstream>
#include <map>
#include <sstream>

#include "core/common/json.hpp"
#include "server_harness.hpp"
#include "tests/support/cli_run.hpp"

namespace safetymap::testing {
namespace {

using ::testing::HasSubstr;

const std::string kIiwa =
    std::string(SAFETYMAP_SOURCE_DIR) + "/tests/fixtures/iiwa14_primitive_collision.urdf";
const std::string kIiwaOptions =
    " --link-capsule iiwa_link_6=0.06,0,0,0,0,0.081,0 --link-capsule iiwa_link_7=0.05"
    " --link-region iiwa_link_2=chest";

std::string file_text(const std::string& path) {
  std::ifstream in(path);
  std::stringstream text;
  text << in.rdbuf();
  return text.str();
}

double field(const Json& object, const char* key) {
  return object.contains(key) ? object[key].get<double>() : 0.0;  // proto3 JSON omits zeros
}

class WholeArmViews : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new TempDir();
    server_ = new ServerProcess(*dir_, dir_->file("whole_arm_views.db"));
  }
  static void TearDownTestSuite() {
    delete server_;
    delete dir_;
  }
  std::unique_ptr<pb::SafetyMap::Stub> stub_ = server_->stub();
  static TempDir* dir_;
  static ServerProcess* server_;
};
TempDir* WholeArmViews::dir_ = nullptr;
ServerProcess* WholeArmViews::server_ = nullptr;

// The link of a checked point named LINK:POINT (the points after the tip here), else "".
std::string link_of(const Json& points, std::size_t p) {
  if (p == 0) return {};
  const std::string name = points[p]["name"].get<std::string>();
  return name.substr(0, name.find(':'));
}

// --plot on the iiwa 14 with its collision cylinders and a capsule: one panel per link that
// limits somewhere (counted here from the reply's numbers), each with the number of samples or
// grid points where it limits; the SVG parses; local and remote draw the same file.
TEST_F(WholeArmViews, PlotHasOnePanelPerLimitingLink) {
  const CliRun registered = run_cli("register --server " + server_->address() + " --urdf " + kIiwa +
                                    " --name iiwa_plot" + kIiwaOptions);
  ASSERT_EQ(registered.status, 0) << registered.err;
  const std::string csv = dir_->file("plot_path.csv");
  std::ofstream(csv) << "t,q1,q2,q3,q4,q5,q6,q7\n"
                        "0,0,0.3,0,-0.8,0,0.5,0\n"
                        "0.5,0.6,0.6,0.3,-1.1,0.4,0.2,0.5\n"
                        "1,1.2,0.9,0.5,-1.4,0.8,-0.2,1\n"
                        "1.4,1.5,1.2,0.2,-1.0,0.4,-0.5,1.4\n";
  const std::string flags = " --trajectory " + csv + " --region hand_fingers --resolution 4 --json";
  for (const bool optimal : {false, true}) {
    SCOPED_TRACE(optimal ? "time-optimal" : "retimed segments");
    const std::string timing =
        optimal ? " --time-optimal --grid 100 --acceleration-limits 8,8,8,8,8,8,8" : "";
    const std::string svg_path = dir_->file(optimal ? "optimal.svg" : "linear.svg");
    const std::string local_path = dir_->file(optimal ? "optimal_local.svg" : "linear_local.svg");
    const CliRun remote = run_cli("check-trajectory --server " + server_->address() +
                                  " --robot iiwa_plot" + flags + timing + " --plot " + svg_path);
    const CliRun local = run_cli("local check-trajectory --urdf " + kIiwa + kIiwaOptions + flags +
                                 timing + " --plot " + local_path);
    ASSERT_EQ(remote.status, 0) << remote.err;
    ASSERT_EQ(local.status, 0) << local.err;
    const std::string svg = file_text(svg_path);
    std::string local_svg = file_text(local_path);  // titled with the URDF's robot name
    for (std::size_t at; (at = local_svg.find(", iiwa14<")) != std::string::npos;) {
      local_svg.replace(at, 9, ", iiwa_plot<");
    }
    EXPECT_TRUE(svg == local_svg);
    EXPECT_EQ(std::system(("xmllint --noout " + svg_path).c_str()), 0);

    // Where each link limits: the point with the largest ratio (the smallest s-dot bound) of all
    // points at each sample (grid point), the first on a tie.
    const Json reply = parse_json(remote.out, "the reply");
    const Json& points = reply["points"];
    ASSERT_GT(points.size(), 100u);  // the tip, 5 cylinders of 32 points, 2 capsule ends
    std::map<std::string, int> limiting;
    std::map<std::string, int> links;
    for (std::size_t p = 1; p < points.size(); ++p) links[link_of(points, p)] = 0;
    if (optimal) {
      for (const Json& g : reply["time_optimal"]["grid"]) {
        double smallest = INFINITY;
        std::string owner;
        for (std::size_t p = 0; p < points.size(); ++p) {
          const Json& speed = g["points"][p];
          if (!speed.contains("permitted_mps")) continue;
          const double bound = field(speed, "permitted_mps") / field(speed, "speed_per_sdot_mps");
          if (std::isfinite(bound) && bound < smallest) {
            smallest = bound;
            owner = link_of(points, p);
          }
        }
        if (!owner.empty()) ++limiting[owner];
      }
    } else {
      for (const Json& s : reply["samples"]) {
        double largest = 0.0;
        std::string owner;
        for (std::size_t p = 0; p < points.size(); ++p) {
          const Json& speed = s["points"][p];
          if (!speed.contains("permitted_mps") || !(field(speed, "speed_mps") > 0.0)) continue;
          const double ratio = field(speed, "speed_mps") / field(speed, "permitted_mps");
          if (ratio > largest) {
            largest = ratio;
            owner = link_of(points, p);
          }
        }
        if (!owner.empty()) ++limiting[owner];
      }
    }
    ASSERT_FALSE(limiting.empty()) << "no link limits anywhere: the test's path is too gentle";
    const std::string panel = optimal ? "<g data-panel=\"link\" data-link=\"" : " data-link=\"";
    EXPECT_EQ(occurrences(svg, panel), limiting.size());
    for (const auto& [link, count] : limiting) {
      EXPECT_THAT(svg,
                  HasSubstr(panel + link + "\" data-limiting=\"" + std::to_string(count) + "\">"));
    }
    if (limiting.size() < links.size()) {
      EXPECT_THAT(svg, HasSubstr("links that never limit"));
    }
    EXPECT_THAT(svg, ::testing::Not(HasSubstr("data-point=\"iiwa_link_6:capsule0.end1\"")));
  }
}

// StreamSpeedLimit with the robot's link shapes: the scaling covers the whole arm. At a state
// where the elbow's capsule moves fastest, a link point limits (not the tip), and the reply's
// ratio and limiting point are QueryPoint's `limiting` at the same state and regions.
TEST_F(WholeArmViews, StreamSpeedLimitScalingCoversTheWholeArm) {
  pb::RegisterRobotRequest request;
  request.set_name("iiwa_stream");
  request.set_urdf(file_text(kIiwa));
  pb::LinkCapsule* capsule = request.add_link_capsules();
  capsule->set_link("iiwa_link_3");
  capsule->set_radius_m(0.08);
  for (const double v : {0.0, 0.0, 0.0, 0.0, 0.0, 0.2}) capsule->add_segment_m(v);
  // Links 6 and 7 carry collision meshes that this raw request sends no hull of: capsules there.
  pb::LinkCapsule* wrist = request.add_link_capsules();
  wrist->set_link("iiwa_link_6");
  wrist->set_radius_m(0.06);
  for (const double v : {0.0, 0.0, 0.0, 0.0, 0.081, 0.0}) wrist->add_segment_m(v);
  pb::LinkCapsule* flange = request.add_link_capsules();
  flange->set_link("iiwa_link_7");
  flange->set_radius_m(0.05);
  pb::RegisterRobotResponse registered;
  ASSERT_TRUE(stub_->RegisterRobot(context().get(), request, &registered).ok());

  // The shoulder turns fast, the wrist stands still: the elbow sweeps, the tip follows with it.
  const std::vector<double> q = {0.0, 0.9, 0.0, -1.6, 0.0, 0.4, 0.0};
  const std::vector<double> qd = {0.0, 1.4, 0.0, -1.2, 0.0, 0.0, 0.0};
  pb::QueryPointRequest query;
  query.set_robot("iiwa_stream");
  query.add_configurations()->mutable_joint_positions_rad()->Add(q.begin(), q.end());
  query.mutable_joint_velocities_radps()->Add(qd.begin(), qd.end());
  query.mutable_direction()->set_x(1.0);
  query.add_regions("chest");
  pb::QueryPointResponse queried;
  const grpc::Status query_status = stub_->QueryPoint(context().get(), query, &queried);
  ASSERT_TRUE(query_status.ok()) << query_status.error_message();
  const pb::LinkLimiting& link = queried.results(0).limiting();
  ASSERT_FALSE(link.link().empty());

  auto stream_context = context();
  std::unique_ptr<grpc::ClientReaderWriter<pb::SpeedLimitRequest, pb::SpeedLimitResponse>> stream =
      stub_->StreamSpeedLimit(stream_context.get());
  pb::SpeedLimitRequest message;
  message.mutable_setup()->set_robot("iiwa_stream");
  message.mutable_setup()->add_regions("chest");
  message.set_sequence(1);
  message.mutable_joint_positions_rad()->Add(q.begin(), q.end());
  message.mutable_joint_velocities_radps()->Add(qd.begin(), qd.end());
  ASSERT_TRUE(stream->Write(message));
  pb::SpeedLimitResponse reply;
  ASSERT_TRUE(stream->Read(&reply));
  stream->WritesDone();
  const grpc::Status status = stream->Finish();
  ASSERT_TRUE(status.ok()) << status.error_message();

  // The checked points: the tip, then every link point in the chain's order (5 cylinders of 32
  // and the ends of 3 capsules).
  ASSERT_EQ(reply.points_size(), 1 + 5 * 32 + 6);
  EXPECT_EQ(reply.points(0).name(), "tip");
  EXPECT_EQ(reply.points(reply.points_size() - 1).name(), "iiwa_link_7:capsule0.end1");
  EXPECT_EQ(reply.limiting().point(), link.link() + ":" + link.point());
  EXPECT_NE(reply.limiting().point(), "tip");
  EXPECT_EQ(reply.limiting().region(), link.region());
  EXPECT_EQ(reply.limiting().speed_mps(), link.speed_mps());
  EXPECT_EQ(reply.limiting().permitted_mps(), link.permitted_mps());
  EXPECT_EQ(reply.max_ratio(), link.ratio());
  EXPECT_EQ(reply.scaling(), std::min(1.0, 1.0 / link.ratio()));
  // The same stream on the same URDF without its collision elements checks the tip alone, which
  // permits more.
  pb::RegisterRobotRequest tip_only;
  tip_only.set_name("iiwa_tip_only");
  std::string urdf = file_text(kIiwa);
  const std::size_t after_comment = urdf.find("-->");  // which names <collision> too
  for (std::size_t at; (at = urdf.find("<collision>", after_comment)) != std::string::npos;) {
    urdf.erase(at, urdf.find("</collision>", at) + std::string("</collision>").size() - at);
  }
  tip_only.set_urdf(urdf);
  const grpc::Status tip_only_status = stub_->RegisterRobot(context().get(), tip_only, &registered);
  ASSERT_TRUE(tip_only_status.ok()) << tip_only_status.error_message();
  ASSERT_EQ(registered.robot().link_shapes_size(), 0);
  auto tip_context = context();
  auto tip_stream = stub_->StreamSpeedLimit(tip_context.get());
  message.mutable_setup()->set_robot("iiwa_tip_only");
  ASSERT_TRUE(tip_stream->Write(message));
  pb::SpeedLimitResponse tip_reply;
  ASSERT_TRUE(tip_stream->Read(&tip_reply));
  tip_stream->WritesDone();
  ASSERT_TRUE(tip_stream->Finish().ok());
  ASSERT_EQ(tip_reply.points_size(), 1);
  EXPECT_EQ(tip_reply.limiting().point(), "tip");
  EXPECT_LT(tip_reply.max_ratio(), reply.max_ratio());
  EXPECT_GT(tip_reply.scaling(), reply.scaling());
}

// The second public URDF: the Kinova JACO2 7-DOF arm's collision spheres (Drake's
// j2s7s300_arm_sphere_collision.urdf, tests/fixtures/README.md): 46 spheres on the moving
// links listed by GetRobot with their source, none on the link fixed to the base; a trajectory
// check compares every sphere's leading point, local and remote alike, and a sphere limits it.
TEST_F(WholeArmViews, PublicJacoUrdfShapesAndTrajectoryCheck) {
  const std::string jaco =
      std::string(SAFETYMAP_SOURCE_DIR) + "/tests/fixtures/jaco2_7dof_sphere_collision.urdf";
  const CliRun registered =
      run_cli("register --server " + server_->address() + " --urdf " + jaco + " --name jaco");
  ASSERT_EQ(registered.status, 0) << registered.err;
  pb::GetRobotRequest get;
  get.set_robot("jaco");
  pb::GetRobotResponse got;
  ASSERT_TRUE(stub_->GetRobot(context().get(), get, &got).ok());
  const pb::Robot& robot = got.robot();
  EXPECT_EQ(robot.dof(), 7);
  ASSERT_EQ(robot.link_shapes_size(), 46);
  std::map<std::string, int> per_link;
  for (const pb::LinkShape& shape : robot.link_shapes()) {
    EXPECT_EQ(shape.kind(), "sphere");
    EXPECT_EQ(shape.source(), "urdf_collision");
    EXPECT_EQ(shape.name(), "sphere" + std::to_string(per_link[shape.link()]++));
  }
  const std::map<std::string, int> expected = {{"j2s7s300_link_1", 7},  {"j2s7s300_link_2", 10},
                                               {"j2s7s300_link_3", 11}, {"j2s7s300_link_4", 12},
                                               {"j2s7s300_link_5", 3},  {"j2s7s300_link_6", 3}};
  EXPECT_EQ(per_link, expected);                          // the base link's five do not move
  const pb::LinkShape& elbow = robot.link_shapes(7 + 9);  // link 2's last sphere
  EXPECT_EQ(elbow.link(), "j2s7s300_link_2");
  EXPECT_EQ(elbow.radius_m(), 0.045);
  EXPECT_EQ(elbow.origin_m().y(), -0.2);
  EXPECT_EQ(elbow.origin_m().x(), 0.0);

  const std::string csv = dir_->file("jaco.csv");
  std::ofstream(csv) << "t,q1,q2,q3,q4,q5,q6,q7\n"
                        "0,0,2.6,0,2.2,0,3.0,0\n"
                        "0.8,0.5,2.9,0.3,2.6,0.4,3.3,0.4\n"
                        "1.6,1.0,3.2,0.6,3.0,0.8,3.6,0.8\n";
  const std::string flags = " --trajectory " + csv + " --region chest --resolution 4 --json";
  const CliRun local = run_cli("local check-trajectory --urdf " + jaco + flags);
  const CliRun remote =
      run_cli("check-trajectory --server " + server_->address() + " --robot jaco" + flags);
  ASSERT_EQ(local.status, 0) << local.err;
  ASSERT_EQ(remote.status, 0) << remote.err;
  EXPECT_EQ(local.out, remote.out);
  const Json reply = parse_json(remote.out, "the reply");
  ASSERT_EQ(reply["points"].size(), 47u);  // the tip and every sphere's leading point
  EXPECT_EQ(reply["points"][1]["name"], "j2s7s300_link_1:sphere0.centre");
  EXPECT_EQ(reply["points"][46]["name"], "j2s7s300_link_6:sphere2.centre");
  const std::string limiting = reply["limiting"]["point"].get<std::string>();
  EXPECT_EQ(limiting.rfind("j2s7s300_link_", 0), 0u) << limiting;
  EXPECT_GT(field(reply, "max_ratio"), 0.0);
  // Link 1's sphere on the joint axis: its centre does not move, so it is not compared.
  ASSERT_EQ(reply["points"][4]["name"], "j2s7s300_link_1:sphere3.centre");
  for (const Json& sample : reply["samples"]) {
    EXPECT_FALSE(sample["points"][4].contains("permitted_mps"));
    EXPECT_TRUE(sample["points"][1].contains("permitted_mps"));
  }
}

}  // namespace
}  // namespace safetymap::testing
