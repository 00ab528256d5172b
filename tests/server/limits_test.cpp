// Every configurable limit of safetymapd against the real server: over the limit the call is
// refused with RESOURCE_EXHAUSTED and a message naming the limit's flag and value; at the limit
// it is accepted. Bad limit values stop the server at start with the flag named.
#include <gmock/gmock.h>

#include "server_harness.hpp"
#include "urdf_text.hpp"

namespace safetymap::testing {
namespace {

using ::testing::HasSubstr;

void expect_status(const grpc::Status& status, grpc::StatusCode code, const std::string& part) {
  EXPECT_EQ(status.error_code(), code) << status.error_message();
  EXPECT_THAT(status.error_message(), HasSubstr(part));
}

void expect_limit(const grpc::Status& status, const std::string& message) {
  expect_status(status, grpc::StatusCode::RESOURCE_EXHAUSTED, message);
}

pb::QueryPointRequest puma_query(int configurations = 1) {
  pb::QueryPointRequest request;
  request.set_robot("puma560");
  const std::vector<double> q = {0.3, 0.8, -1.2, 0.4, 0.9, 0.2};
  for (int i = 0; i < configurations; ++i) {
    request.add_configurations()->mutable_joint_positions_rad()->Add(q.begin(), q.end());
  }
  request.mutable_direction()->set_x(1);
  return request;
}

class Limits : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new TempDir;
    server_ = new ServerProcess(
        *dir_, dir_->file("limits.db"),
        {"--max-urdf-bytes", "20000", "--max-links",   "5",    "--max-joints",     "3",
         "--max-xml-depth",  "8",     "--max-samples", "5000", "--max-directions", "3",
         "--max-points",     "2",     "--max-regions", "2",    "--max-batch",      "3",
         "--max-name-bytes", "32"});
  }
  static void TearDownTestSuite() {
    delete server_;
    delete dir_;
  }
  void SetUp() override { stub_ = server_->stub(); }

  grpc::Status register_robot(const std::string& name, const std::string& urdf) {
    pb::RegisterRobotRequest request;
    request.set_name(name);
    request.set_urdf(urdf);
    pb::RegisterRobotResponse response;
    return stub_->RegisterRobot(context().get(), request, &response);
  }

  static TempDir* dir_;
  static ServerProcess* server_;
  std::unique_ptr<pb::SafetyMap::Stub> stub_;
};

TempDir* Limits::dir_ = nullptr;
ServerProcess* Limits::server_ = nullptr;

TEST_F(Limits, UrdfBytes) {
  expect_limit(register_robot("big", padded_urdf(20001)),
               "urdf bytes: 20001 given, more than the limit 20000 (--max-urdf-bytes)");
  EXPECT_TRUE(register_robot("just_fits", padded_urdf(20000)).ok());
}

TEST_F(Limits, LinksAndJoints) {
  expect_limit(register_robot("six_links", chain_urdf(6)),
               "the URDF has 6 links, more than the limit max_links = 5 (--max-links)");
  expect_limit(register_robot("four_joints", chain_urdf(5)),
               "the URDF has 4 joints, more than the limit max_joints = 3 (--max-joints)");
  EXPECT_TRUE(register_robot("three_joints", chain_urdf(4)).ok());
  // Elements named link or joint below other elements (a transmission's <joint>) do not count.
  const std::string transmission =
      "<transmission name='t'><joint name='j1'/><joint name='j2'/><joint "
      "name='j3'/></transmission>";
  EXPECT_TRUE(register_robot("with_transmission", chain_urdf(4, "revolute", transmission)).ok());
}

TEST_F(Limits, XmlDepthIsCheckedBeforeParsing) {
  // <robot> is depth 1 and its <gazebo> child depth 2: 6 more levels reach the limit of 8.
  const auto urdf = [](int levels) {
    return chain_urdf(2, "revolute", "<gazebo>" + nested_elements(levels) + "</gazebo>");
  };
  expect_limit(
      register_robot("nine_deep", urdf(7)),
      "the URDF nests elements 9 deep, more than the limit max_xml_depth = 8 (--max-xml-depth)");
  EXPECT_TRUE(register_robot("eight_deep", urdf(6)).ok());
  // Markup inside comments, CDATA and attribute values is not nesting.
  const std::string quoted = "<gazebo><!--" + nested_elements(20) + "--><![CDATA[" +
                             nested_elements(20) +
                             "]]><plugin filename='<a><b><c><d><e><f><g>'/></gazebo>";
  EXPECT_TRUE(register_robot("quoted_markup", chain_urdf(3, "revolute", quoted)).ok());
}

TEST_F(Limits, SamplesAndDirectionsPerMap) {
  expect_limit(build(*stub_, "puma560", small_map(5001)).status,
               "samples = 5001 is more than the limit max_samples = 5000 (--max-samples)");
  pb::MapParameters params = small_map(1000);
  for (int i = 0; i < 4; ++i) params.add_directions()->set_x(1.0 + i);
  expect_limit(build(*stub_, "puma560", params).status,
               "directions: 4 given, more than the limit 3 (--max-directions)");
  // A lookup of a map is held to the same limits.
  pb::GetMapRequest get;
  get.mutable_map()->mutable_lookup()->set_robot("puma560");
  *get.mutable_map()->mutable_lookup()->mutable_params() = small_map(5001);
  pb::GetMapResponse map;
  expect_limit(stub_->GetMap(context().get(), get, &map), "(--max-samples)");
}

TEST_F(Limits, PointsRegionsAndBatch) {
  pb::QueryPointResponse response;
  pb::QueryPointRequest request = puma_query(4);
  expect_limit(stub_->QueryPoint(context().get(), request, &response),
               "configurations: 4 given, more than the limit 3 (--max-batch)");
  request = puma_query(3);
  EXPECT_TRUE(stub_->QueryPoint(context().get(), request, &response).ok());

  request = puma_query();
  for (int i = 0; i < 3; ++i) request.add_points()->mutable_position_m()->set_z(0.1 * i);
  expect_limit(stub_->QueryPoint(context().get(), request, &response),
               "points: 3 given, more than the limit 2 (--max-points)");

  request = puma_query();
  for (const char* region : {"chest", "hand_fingers", "skull_forehead"})
    request.add_regions(region);
  expect_limit(stub_->QueryPoint(context().get(), request, &response),
               "regions: 3 given, more than the limit 2 (--max-regions)");

  pb::GetMapRequest get;
  get.mutable_map()->set_map_id(1);
  for (const char* region : {"chest", "hand_fingers", "skull_forehead"}) get.add_regions(region);
  pb::GetMapResponse map;
  expect_limit(stub_->GetMap(context().get(), get, &map),
               "regions: 3 given, more than the limit 2 (--max-regions)");
}

TEST_F(Limits, NameBytes) {
  const std::string long_name(33, 'n');
  expect_limit(register_robot(long_name, chain_urdf(2)),
               "name: 33 bytes, more than the limit 32 (--max-name-bytes)");
  pb::QueryPointRequest request = puma_query();
  request.add_points()->set_name(long_name);
  pb::QueryPointResponse response;
  expect_limit(stub_->QueryPoint(context().get(), request, &response),
               "points[0].name: 33 bytes, more than the limit 32 (--max-name-bytes)");
  request = puma_query();
  request.add_regions(long_name);
  expect_limit(stub_->QueryPoint(context().get(), request, &response), "regions[0]: 33 bytes");
  EXPECT_TRUE(register_robot(std::string(32, 'n'), chain_urdf(3)).ok());
}

TEST(LimitsOfMessages, RequestAndReplyBytes) {
  TempDir dir;
  ServerProcess server(dir, dir.file("message.db"),
                       {"--max-message-bytes", "8192", "--max-urdf-bytes", "65536",
                        "--max-request-bytes", "140000"});
  auto stub = server.stub();
  // A request over the limit is refused by gRPC before any handler runs.
  pb::RegisterRobotRequest big;
  big.set_name("big");
  big.set_urdf(padded_urdf(150000));
  pb::RegisterRobotResponse registered;
  const grpc::Status status = stub->RegisterRobot(context().get(), big, &registered);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << status.error_message();
  EXPECT_THAT(status.error_message(), HasSubstr("140000"));

  // A reply over the limit is refused by the handler, with the flag named.
  const BuildRun run = build(*stub, "puma560", small_map(2000));
  ASSERT_TRUE(run.status.ok()) << run.status.error_message();
  pb::GetMapRequest get;
  get.mutable_map()->set_map_id(run.result.map().map_id());
  pb::GetMapResponse map;
  expect_limit(stub->GetMap(context().get(), get, &map),
               "more than the limit 8192 (--max-message-bytes)");
  get.add_cuboids(0);
  get.add_directions(0);
  EXPECT_TRUE(stub->GetMap(context().get(), get, &map).ok());
  EXPECT_EQ(server.health_status(), health::HealthCheckResponse::SERVING);
}

TEST(LimitsOfModels, TenThousandLinksUnderARaisedLimitAreRefusedCleanly) {
  TempDir dir;
  ServerProcess server(
      dir, dir.file("links.db"),
      {"--max-links", "20000", "--max-joints", "20000", "--max-urdf-bytes", "16000000"});
  pb::RegisterRobotRequest request;
  request.set_name("long_chain");
  request.set_urdf(chain_urdf(10000));
  pb::RegisterRobotResponse response;
  expect_status(server.stub()->RegisterRobot(context(60).get(), request, &response),
                grpc::StatusCode::INVALID_ARGUMENT, "more than the limit max_dof = 32");
  request.set_urdf(chain_urdf(10000, "fixed"));
  expect_status(server.stub()->RegisterRobot(context(60).get(), request, &response),
                grpc::StatusCode::INVALID_ARGUMENT, "no movable joint");
  EXPECT_EQ(server.health_status(), health::HealthCheckResponse::SERVING);
}

TEST(LimitsOfFlags, BadValuesStopTheServerNamingTheFlag) {
  TempDir dir;
  const std::vector<std::pair<std::vector<std::string>, std::string>> cases = {
      {{"--max-xml-depth", "1"},
       "max-xml-depth: '1' is out of range; it must be an integer from 2 to 10000"},
      {{"--max-links", "0"},
       "max-links: '0' is out of range; it must be an integer from 1 to 1000000"},
      {{"--max-joints", "-1"},
       "max-joints: '-1' is out of range; it must be an integer from 0 to 1000000"},
      {{"--max-name-bytes", "many"}, "max-name-bytes: 'many' must be an integer from 1 to 65536"},
  };
  for (const auto& [flags, message] : cases) {
    ServerProcess server(dir, dir.file("flags.db"), flags, WaitFor::kNothing);
    EXPECT_EQ(server.wait(20.0), 2) << message;
    EXPECT_THAT(server.log(), HasSubstr(message));
  }
}

}  // namespace
}  // namespace safetymap::testing
