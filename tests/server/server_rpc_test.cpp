// Every RPC of safetymap.v1.SafetyMap against the real safetymapd, with the numbers checked
// against the engine run in-process, and every error code with its message.
#include <gmock/gmock.h>

#include "core/biomech/iso_ts_15066.hpp"
#include "engine/service.hpp"
#include "rpc/convert.hpp"
#include "server_harness.hpp"
#include "storage/sqlite/sqlite_store.hpp"

namespace safetymap::testing {
namespace {

using ::testing::HasSubstr;

// The engine in-process over a throwaway store: the reference for every figure.
struct Reference {
  storage::SqliteStore store{":memory:"};
  engine::Service service{store};
  Reference() { service.register_shipped_robots(); }
};

class Rpc : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new TempDir();
    server_ = new ServerProcess(
        *dir_, dir_->file("rpc.db"),
        {"--max-batch", "5", "--max-samples", "50000", "--max-urdf-bytes", "100000"});
  }
  static void TearDownTestSuite() {
    delete server_;
    delete dir_;
  }
  std::unique_ptr<pb::SafetyMap::Stub> stub_ = server_->stub();
  static TempDir* dir_;
  static ServerProcess* server_;
};
TempDir* Rpc::dir_ = nullptr;
ServerProcess* Rpc::server_ = nullptr;

void add_q(pb::QueryPointRequest& request, const std::vector<double>& q) {
  request.add_configurations()->mutable_joint_positions_rad()->Add(q.begin(), q.end());
}

void expect_status(const grpc::Status& status, grpc::StatusCode code, const std::string& text) {
  EXPECT_EQ(status.error_code(), code) << status.error_message();
  EXPECT_THAT(status.error_message(), HasSubstr(text));
}

void expect_stats(const pb::Stats& got, const Stats& want) {
  EXPECT_EQ(got.min(), want.min);
  EXPECT_EQ(got.p05(), want.p05);
  EXPECT_EQ(got.median(), want.median);
  EXPECT_EQ(got.p95(), want.p95);
  EXPECT_EQ(got.max(), want.max);
}

TEST_F(Rpc, ListAndGetRobots) {
  pb::ListRobotsResponse list;
  ASSERT_TRUE(stub_->ListRobots(context().get(), {}, &list).ok());
  ASSERT_GE(list.robots_size(), 3);
  EXPECT_EQ(list.robots(0).name(), "puma560");
  EXPECT_EQ(list.robots(0).dof(), 6);
  EXPECT_EQ(list.robots(1).name(), "panda");
  EXPECT_EQ(list.robots(1).dof(), 7);
  EXPECT_EQ(list.robots(2).name(), "ur5e");

  pb::GetRobotRequest request;
  request.set_robot(std::to_string(list.robots(0).id()));
  request.set_include_urdf(true);
  pb::GetRobotResponse robot;
  ASSERT_TRUE(stub_->GetRobot(context().get(), request, &robot).ok());
  EXPECT_EQ(robot.robot().name(), "puma560");
  EXPECT_EQ(robot.robot().joints_size(), 6);
  EXPECT_EQ(robot.robot().joints(0).name(), "joint1");
  EXPECT_GT(robot.robot().joints(0).velocity_limit_radps(), 0);
  EXPECT_THAT(robot.urdf(), HasSubstr("<robot"));

  request.set_robot("no_such_robot");
  expect_status(stub_->GetRobot(context().get(), request, &robot), grpc::StatusCode::NOT_FOUND,
                "robot 'no_such_robot' does not exist; no registered name is close to it "
                "(ListRobots lists all 3)");
  request.set_robot("");
  expect_status(stub_->GetRobot(context().get(), request, &robot),
                grpc::StatusCode::INVALID_ARGUMENT, "robot: required");
}

TEST_F(Rpc, RegisterIsIdempotentAndDeleteRemovesMaps) {
  pb::RegisterRobotRequest request;
  request.set_name("planar_rpc");
  request.set_urdf(kPlanarUrdf);
  auto* o = request.add_overrides();
  o->set_joint("j2");
  o->set_velocity_limit_radps(1.5);
  pb::RegisterRobotResponse first, second;
  ASSERT_TRUE(stub_->RegisterRobot(context().get(), request, &first).ok());
  EXPECT_EQ(first.robot().dof(), 2);
  EXPECT_EQ(first.robot().tip_link(), "l2");
  EXPECT_EQ(first.robot().joints(1).velocity_limit_radps(), 1.5);
  ASSERT_EQ(first.robot().overrides_size(), 1);
  ASSERT_TRUE(stub_->RegisterRobot(context().get(), request, &second).ok());
  EXPECT_EQ(first.robot().id(), second.robot().id());  // same content: same robot

  // The same name with other content.
  request.mutable_overrides(0)->set_velocity_limit_radps(1.7);
  expect_status(stub_->RegisterRobot(context().get(), request, &second),
                grpc::StatusCode::ALREADY_EXISTS, "planar_rpc");
  request.set_name("12345");
  expect_status(stub_->RegisterRobot(context().get(), request, &second),
                grpc::StatusCode::INVALID_ARGUMENT, "all digits");
  request.set_name("broken");
  request.set_urdf("<robot name='x'><link name='a'/></robot>");
  EXPECT_EQ(stub_->RegisterRobot(context().get(), request, &second).error_code(),
            grpc::StatusCode::INVALID_ARGUMENT);
  request.set_urdf(std::string(100001, ' '));
  expect_status(stub_->RegisterRobot(context().get(), request, &second),
                grpc::StatusCode::RESOURCE_EXHAUSTED, "--max-urdf-bytes");

  // A map of the robot, then delete: the robot and its maps are gone.
  const BuildRun run = build(*stub_, "planar_rpc", small_map(500));
  ASSERT_TRUE(run.status.ok()) << run.status.error_message();
  pb::DeleteRobotRequest del;
  del.set_robot("planar_rpc");
  pb::DeleteRobotResponse deleted;
  ASSERT_TRUE(stub_->DeleteRobot(context().get(), del, &deleted).ok());
  EXPECT_EQ(deleted.robot_id(), first.robot().id());
  EXPECT_EQ(deleted.maps_deleted(), 1);
  pb::GetMapRequest get;
  get.mutable_map()->set_map_id(run.result.map().map_id());
  pb::GetMapResponse map;
  expect_status(stub_->GetMap(context().get(), get, &map), grpc::StatusCode::NOT_FOUND,
                "does not exist");
  expect_status(stub_->DeleteRobot(context().get(), del, &deleted), grpc::StatusCode::NOT_FOUND,
                "robot 'planar_rpc' does not exist");
}

TEST_F(Rpc, GetMapMatchesTheEngine) {
  pb::GetMapRequest request;
  request.mutable_map()->mutable_lookup()->set_robot("puma560");
  *request.mutable_map()->mutable_lookup()->mutable_params() = small_map(2000, 7);
  pb::GetMapResponse response;
  expect_status(stub_->GetMap(context().get(), request, &response),
                grpc::StatusCode::FAILED_PRECONDITION,
                "has no map with these parameters yet; build it with BuildMap");

  const BuildRun run = build(*stub_, "puma560", small_map(2000, 7));
  ASSERT_TRUE(run.status.ok()) << run.status.error_message();
  request.add_regions("hand_fingers");
  request.add_regions("chest");
  request.set_contact(pb::CONTACT_TYPE_QUASI_STATIC);
  ASSERT_TRUE(stub_->GetMap(context().get(), request, &response).ok());
  EXPECT_EQ(response.map().map_id(), run.result.map().map_id());
  EXPECT_EQ(response.map().sample_count(), 2000);

  Reference ref;
  MapParams params;
  params.samples = 2000;
  params.seed = 7;
  const engine::MapHandle local =
      ref.service.build_map(ref.service.robot("puma560").record.id, params);
  const SafetyMap& map = *local.map;
  ASSERT_EQ(response.cuboids_size(), static_cast<int>(map.cuboids.size()));
  EXPECT_EQ(response.map().checksum(), local.record.checksum);
  IsoOptions iso{{"hand_fingers", "chest"}, ContactType::kQuasiStatic};
  for (int c = 0; c < response.cuboids_size(); c += 17) {
    const pb::Cuboid& got = response.cuboids(c);
    EXPECT_EQ(got.index_x(), map.cuboids[c].index.x());
    EXPECT_EQ(got.sample_count(), static_cast<std::int64_t>(map.cuboids[c].samples.size()));
    ASSERT_EQ(got.directions_size(), 6);
    for (int d = 0; d < 6; ++d) {
      const DirectionSummary& want = map.summaries[c * 6 + d];
      expect_stats(got.directions(d).reflected_mass_kg(), want.reflected_mass_kg);
      expect_stats(got.directions(d).omega_free_mps(), want.omega_free_mps);
      const auto regions = map_iso_summaries(map, c, d, iso);
      ASSERT_EQ(got.directions(d).regions_size(), 2);
      expect_stats(got.directions(d).regions(1).safe_velocity_mps(), regions[1].safe_velocity_mps);
      EXPECT_EQ(got.directions(d).regions(1).fraction_faster(), regions[1].fraction_faster);
    }
  }

  // Restricted to one cuboid and direction.
  request.add_cuboids(3);
  request.add_directions(4);
  ASSERT_TRUE(stub_->GetMap(context().get(), request, &response).ok());
  ASSERT_EQ(response.cuboids_size(), 1);
  EXPECT_EQ(response.cuboids(0).cuboid_id(), 3);
  ASSERT_EQ(response.cuboids(0).directions_size(), 1);
  EXPECT_EQ(response.cuboids(0).directions(0).direction(), 4);

  request.set_cuboids(0, 100000);
  expect_status(stub_->GetMap(context().get(), request, &response),
                grpc::StatusCode::INVALID_ARGUMENT, "cuboids[0] = 100000 does not exist");
  request.set_cuboids(0, 3);
  request.add_regions("tail");
  expect_status(stub_->GetMap(context().get(), request, &response),
                grpc::StatusCode::INVALID_ARGUMENT, "tail");
  request.Clear();
  expect_status(stub_->GetMap(context().get(), request, &response),
                grpc::StatusCode::INVALID_ARGUMENT, "give a map_id or a lookup");
  request.mutable_map()->set_map_id(987654);
  expect_status(stub_->GetMap(context().get(), request, &response), grpc::StatusCode::NOT_FOUND,
                "map 987654 does not exist");

  pb::ListMapsRequest list_request;
  list_request.set_robot("puma560");
  pb::ListMapsResponse list;
  ASSERT_TRUE(stub_->ListMaps(context().get(), list_request, &list).ok());
  bool found = false;
  for (const pb::MapInfo& m : list.maps()) {
    if (m.map_id() != run.result.map().map_id()) continue;
    found = true;
    EXPECT_EQ(m.params().seed(), 7u);
    EXPECT_EQ(m.params().samples(), 2000);
    EXPECT_EQ(m.params().directions_size(), 6);
  }
  EXPECT_TRUE(found);
}

TEST_F(Rpc, UpdatePayloadMatchesTheEngine) {
  const BuildRun run = build(*stub_, "puma560", small_map(2000, 1));
  ASSERT_TRUE(run.status.ok()) << run.status.error_message();
  pb::UpdatePayloadRequest request;
  request.mutable_map()->set_map_id(run.result.map().map_id());
  Payload payload;
  payload.mass_kg = 2;
  payload.p_ECm = Vec3(0.05, 0.01, 0.015);
  payload.I_Cm_E = Vec3(0.2, 0.3, 0.4).asDiagonal();
  rpc::to_proto(payload, request.mutable_payload());
  auto* poi = request.add_points();
  poi->set_name("tool");
  poi->mutable_position_m()->set_z(0.1);
  request.add_cuboids(5);
  request.add_cuboids(9);
  request.add_directions(0);
  request.add_directions(4);
  request.add_regions("hand_fingers");
  request.set_velocities(true);
  pb::UpdatePayloadResponse response;
  ASSERT_TRUE(stub_->UpdatePayload(context().get(), request, &response).ok());
  EXPECT_EQ(response.mass_matrix_evaluations(), 0u);
  ASSERT_EQ(response.cells_size(), 4);

  Reference ref;
  MapParams params;
  params.samples = 2000;
  const engine::MapHandle local =
      ref.service.build_map(ref.service.robot("puma560").record.id, params);
  payload.points = {{"tool", Vec3(0, 0, 0.1)}};
  PayloadMapOptions options;
  options.cuboids = {5, 9};
  options.directions = {0, 4};
  options.velocities = true;
  options.iso.regions = {"hand_fingers"};
  const PayloadMapResult want = ref.service.payload_on_map(local.record.id, payload, options);
  for (int i = 0; i < 4; ++i) {
    const pb::PayloadCell& got = response.cells(i);
    EXPECT_EQ(got.cuboid_id(), want.cells[i].cuboid);
    EXPECT_EQ(got.direction(), want.cells[i].direction);
    ASSERT_EQ(got.points_size(), 2);
    EXPECT_EQ(got.points(1).name(), "tool");
    for (int p = 0; p < 2; ++p) {
      expect_stats(got.points(p).reflected_mass_kg(), want.cells[i].points[p].reflected_mass_kg);
      expect_stats(got.points(p).omega_free_mps(), want.cells[i].points[p].omega_free_mps);
      expect_stats(got.points(p).lever_arm_mps(), want.cells[i].points[p].lever_arm_mps);
      expect_stats(got.points(p).regions(0).allowed_velocity_mps(),
                   want.cells[i].points[p].regions[0].allowed_velocity_mps);
    }
  }

  request.mutable_payload()->set_mass_kg(-1);
  expect_status(stub_->UpdatePayload(context().get(), request, &response),
                grpc::StatusCode::INVALID_ARGUMENT, "mass");
  request.clear_payload();
  expect_status(stub_->UpdatePayload(context().get(), request, &response),
                grpc::StatusCode::INVALID_ARGUMENT, "payload: required");
  for (int i = 0; i < 70; ++i) request.add_points();
  expect_status(stub_->UpdatePayload(context().get(), request, &response),
                grpc::StatusCode::RESOURCE_EXHAUSTED, "--max-points");
}

TEST_F(Rpc, QueryPointMatchesTheEngine) {
  pb::QueryPointRequest request;
  request.set_robot("puma560");
  const std::vector<std::vector<double>> qs = {{0.3, 0.8, -1.2, 0.4, 0.9, 0.2},
                                               {0, 0.5, -0.5, 0.1, 0.2, 0.3}};
  for (const auto& q : qs)
    request.add_configurations()->mutable_joint_positions_rad()->Add(q.begin(), q.end());
  request.mutable_direction()->set_x(1);
  request.mutable_axis()->set_z(1);
  Payload payload;
  payload.mass_kg = 2;
  payload.p_ECm = Vec3(0.05, 0.01, 0.015);
  payload.I_Cm_E = Vec3(0.2, 0.3, 0.4).asDiagonal();
  rpc::to_proto(payload, request.mutable_payload());
  auto* poi = request.add_points();
  poi->mutable_position_m()->set_z(0.1);
  request.set_method(pb::UPDATE_METHOD_ROTATION_LOCKED);
  request.add_regions("hand_fingers");
  request.add_regions("face");
  pb::QueryPointResponse response;
  ASSERT_TRUE(stub_->QueryPoint(context().get(), request, &response).ok());
  ASSERT_EQ(response.results_size(), 2);

  Reference ref;
  engine::QueryRequest local;
  local.u = Vec3::UnitX();
  local.axis = Vec3::UnitZ();
  local.payload = payload;
  local.points = {{"poi0", Vec3(0, 0, 0.1)}};
  local.method = UpdateMethod::kRotationLocked;
  const std::int64_t id = ref.service.robot("puma560").record.id;
  for (int i = 0; i < 2; ++i) {
    const engine::QueryResult want =
        ref.service.query(id, Eigen::Map<const VecX>(qs[i].data(), 6), local);
    const pb::ConfigurationResult& got = response.results(i);
    EXPECT_EQ(got.tip().reflected_mass().mass_kg(), want.tip_mass.mass_kg);
    EXPECT_EQ(got.points(0).name(), "poi0");
    EXPECT_EQ(got.points(0).reflected_mass().mass_kg(), want.point_mass[0].mass_kg);
    EXPECT_EQ(got.method().method_mass().mass_kg(), want.method.method_mass.mass_kg);
    EXPECT_EQ(got.method().relative_error(), want.method.relative_error);
    EXPECT_EQ(got.tip().max_velocity().omega_zero().velocity_mps(),
              want.tip.modes.omega_zero.velocity_mps);
    EXPECT_EQ(got.tip().max_velocity().omega_axis().velocity_mps(),
              want.tip.modes.omega_axis->velocity_mps);
    EXPECT_EQ(got.points(0).max_velocity().lever_arm().velocity_mps(),
              want.points[0].lever_arm.velocity_mps);
    EXPECT_EQ(got.points(0).max_velocity().worst_case_component().velocity_mps(),
              want.points[0].modes.worst_case_component.velocity_mps);
    ASSERT_EQ(got.tip().max_velocity().omega_free().joint_velocity_radps_size(), 6);
    const SafeVelocity hand =
        safe_velocity(want.tip_mass.mass_kg, "hand_fingers", ContactType::kTransient);
    ASSERT_EQ(got.tip().safe_velocity_size(), 2);
    EXPECT_EQ(got.tip().safe_velocity(0).v_max_mps(), hand.v_max_m_per_s);
    EXPECT_EQ(got.tip().safe_velocity(0).allowed_velocity_mps(),
              std::min(hand.v_max_m_per_s, want.tip.modes.omega_free.velocity_mps));
    EXPECT_FALSE(got.tip().safe_velocity(1).permitted());  // no transient contact with the face
    // The reply converts back to the engine's result.
    const engine::QueryResult back = rpc::from_proto(got);
    EXPECT_EQ(back.tip.modes.omega_free.num_saturated, want.tip.modes.omega_free.num_saturated);
  }
}

// The payload's shape and the points' contacts over the API: the leading point of QueryPoint and
// UpdatePayload equals the engine's, bit for bit, with the stricter limit and which one binds.
TEST_F(Rpc, ShapeAndContactsMatchTheEngine) {
  Payload payload;
  payload.mass_kg = 2;
  payload.p_ECm = Vec3(0.05, 0.01, 0.015);
  payload.I_Cm_E = Vec3(0.2, 0.3, 0.4).asDiagonal();
  payload.shape =
      PayloadShape{BoxShape{Vec3(0.02, 0, 0.08), Vec3(0.04, 0.03, 0.06), Mat3::Identity()}};
  payload.leading_contact = PressureContact{"sternum", 0.5};
  const std::vector<PointOfInterest> points = {
      {"tool", Vec3(0, 0, 0.1), PressureContact{"palm_dominant", 0.25}}};

  pb::QueryPointRequest query;
  query.set_robot("puma560");
  add_q(query, {0.3, 0.8, -1.2, 0.4, 0.9, 0.2});
  query.mutable_direction()->set_y(1);
  rpc::to_proto(payload, query.mutable_payload());
  rpc::to_proto(points, query.mutable_points());
  query.add_regions("chest");
  pb::QueryPointResponse response;
  ASSERT_TRUE(stub_->QueryPoint(context().get(), query, &response).ok());
  EXPECT_THAT(response.warnings(),
              ::testing::Contains(HasSubstr("payload.shape: its leading point")));
  // The payload is validated once (engine::validate_query returns its warnings): the reply
  // holds validate_payload's warnings, each once and in order, and nothing else.
  EXPECT_THAT(response.warnings(), ::testing::ElementsAreArray(validate_payload(payload)));

  Reference ref;
  engine::QueryRequest local;
  local.u = Vec3::UnitY();
  local.payload = payload;
  local.points = points;
  local.iso.regions = {"chest"};
  const VecX q = (VecX(6) << 0.3, 0.8, -1.2, 0.4, 0.9, 0.2).finished();
  const engine::QueryResult want =
      ref.service.query(ref.service.robot("puma560").record.id, q, local);
  ASSERT_TRUE(want.leading.has_value());
  const pb::PointResult& leading = response.results(0).leading();
  EXPECT_EQ(leading.name(), "leading");
  EXPECT_EQ(rpc::from_proto(leading.position_m()), want.leading->p_EP);
  EXPECT_EQ(leading.reflected_mass().mass_kg(), want.leading->mass.mass_kg);
  EXPECT_EQ(leading.max_velocity().omega_free().velocity_mps(),
            want.leading->velocities.modes.omega_free.velocity_mps);
  ASSERT_EQ(leading.safe_velocity_size(), 1);
  EXPECT_EQ(leading.safe_velocity(0).binding(), pb::BINDING_LIMIT_PRESSURE);  // 2 x 60 N < 280 N
  EXPECT_EQ(leading.safe_velocity(0).force_limit_n(), 120.0);
  EXPECT_EQ(leading.safe_velocity(0).pressure_force_n(), 120.0);
  EXPECT_EQ(leading.safe_velocity(0).force_form_v_max_mps(),
            want.leading->velocities.regions[0].limit.force_form_v_max_m_per_s);
  EXPECT_EQ(leading.safe_velocity(0).v_max_mps(),
            leading.safe_velocity(0).pressure_form_v_max_mps());
  // The tool point: chest by force (its contact is on the hand), then its own region by pressure.
  const pb::PointResult& tool = response.results(0).points(0);
  ASSERT_EQ(tool.safe_velocity_size(), 2);
  EXPECT_EQ(tool.safe_velocity(0).region(), "chest");
  EXPECT_EQ(tool.safe_velocity(0).binding(), pb::BINDING_LIMIT_FORCE);
  EXPECT_FALSE(tool.safe_velocity(0).has_pressure_force_n());
  EXPECT_THAT(tool.safe_velocity(0).note(), HasSubstr("force limit only"));
  EXPECT_EQ(tool.safe_velocity(1).region(), "hand_fingers");
  EXPECT_EQ(tool.safe_velocity(1).binding(), pb::BINDING_LIMIT_PRESSURE);
  EXPECT_EQ(tool.safe_velocity(1).v_max_mps(), want.points[0].regions[1].limit.v_max_m_per_s);

  // UpdatePayload: the leading point is the last point of every cell.
  const BuildRun run = build(*stub_, "puma560", small_map(2000, 1));
  ASSERT_TRUE(run.status.ok()) << run.status.error_message();
  pb::UpdatePayloadRequest update;
  update.mutable_map()->set_map_id(run.result.map().map_id());
  rpc::to_proto(payload, update.mutable_payload());
  rpc::to_proto(points, update.mutable_points());
  update.add_cuboids(5);
  update.add_directions(1);
  update.add_regions("chest");
  update.set_velocities(true);
  pb::UpdatePayloadResponse updated;
  ASSERT_TRUE(stub_->UpdatePayload(context().get(), update, &updated).ok());
  // The call validates the payload once, with validate_payload's warnings, each once.
  Payload with_points = payload;
  with_points.points = points;
  EXPECT_THAT(updated.warnings(), ::testing::ElementsAreArray(validate_payload(with_points)));
  MapParams params;
  params.samples = 2000;
  const engine::MapHandle map =
      ref.service.build_map(ref.service.robot("puma560").record.id, params);
  PayloadMapOptions options;
  options.cuboids = {5};
  options.directions = {1};
  options.velocities = true;
  options.iso.regions = {"chest"};
  const PayloadMapResult cells = ref.service.payload_on_map(map.record.id, with_points, options);
  ASSERT_EQ(updated.cells(0).points_size(), 3);
  const pb::PointFigures& lead = updated.cells(0).points(2);
  EXPECT_EQ(lead.name(), "leading");
  expect_stats(lead.reflected_mass_kg(), cells.cells[0].points[2].reflected_mass_kg);
  expect_stats(lead.omega_free_mps(), cells.cells[0].points[2].omega_free_mps);
  ASSERT_EQ(lead.regions_size(), 1);
  EXPECT_EQ(lead.regions(0).binding(), pb::BINDING_LIMIT_PRESSURE);
  EXPECT_EQ(lead.regions(0).limit_force_n(), 120.0);
  ASSERT_EQ(updated.cells(0).points(1).regions_size(), 2);
  EXPECT_EQ(updated.cells(0).points(1).regions(1).region(), "hand_fingers");

  // Bad shapes and contacts name the field.
  query.mutable_payload()->mutable_shape()->mutable_box()->mutable_half_extents_m()->set_y(-0.1);
  expect_status(stub_->QueryPoint(context().get(), query, &response),
                grpc::StatusCode::INVALID_ARGUMENT, "payload.shape.box.half_extents_m[1] = -0.1");
  rpc::to_proto(payload, query.mutable_payload());
  query.mutable_points(0)->mutable_contact()->set_location("elbow");
  expect_status(stub_->QueryPoint(context().get(), query, &response),
                grpc::StatusCode::INVALID_ARGUMENT,
                "points[0].contact.location = 'elbow' is not a body location");
  query.mutable_points(0)->clear_contact();
  query.mutable_payload()->clear_shape();
  expect_status(stub_->QueryPoint(context().get(), query, &response),
                grpc::StatusCode::INVALID_ARGUMENT,
                "payload.leading_contact is given without payload.shape");
}

// ListBodyRegions answers core's ISO/TS 15066 table, row for row and field for field, with the
// transient limits twice the quasi-static ones (none for skull/forehead and face).
TEST_F(Rpc, ListBodyRegionsIsCoresTable) {
  pb::ListBodyRegionsResponse reply;
  ASSERT_TRUE(stub_->ListBodyRegions(context().get(), pb::ListBodyRegionsRequest(), &reply).ok());
  const std::span<const BodyRegion> table = body_regions();
  ASSERT_EQ(reply.regions_size(), static_cast<int>(table.size()));
  ASSERT_EQ(reply.regions_size(), 12);
  for (int i = 0; i < reply.regions_size(); ++i) {
    const pb::BodyRegionInfo& got = reply.regions(i);
    const BodyRegion& want = table[static_cast<std::size_t>(i)];
    SCOPED_TRACE(want.name);
    EXPECT_EQ(got.name(), want.name);
    EXPECT_EQ(got.title(), want.title);
    EXPECT_EQ(got.quasi_static_max_force_n(), want.max_force_n);
    EXPECT_EQ(got.transient_permitted(), want.transient_permitted);
    EXPECT_EQ(got.transient_max_force_n(), want.transient_permitted ? 2 * want.max_force_n : 0.0);
    EXPECT_EQ(got.spring_constant_n_per_mm(), want.spring_constant_n_per_mm);
    EXPECT_EQ(got.effective_mass_kg(), want.effective_mass_kg);
    ASSERT_EQ(got.locations_size(), static_cast<int>(want.locations.size()));
    for (int k = 0; k < got.locations_size(); ++k) {
      const BodyLocation& location = want.locations[static_cast<std::size_t>(k)];
      EXPECT_EQ(got.locations(k).name(), location.name);
      EXPECT_EQ(got.locations(k).title(), location.title);
      EXPECT_EQ(got.locations(k).quasi_static_max_pressure_n_per_cm2(),
                location.max_pressure_n_per_cm2);
      EXPECT_EQ(got.locations(k).transient_max_pressure_n_per_cm2(),
                want.transient_permitted ? 2 * location.max_pressure_n_per_cm2 : 0.0);
    }
  }
  EXPECT_EQ(reply.regions(0).name(), "skull_forehead");
  EXPECT_FALSE(reply.regions(0).transient_permitted());
  // Every region the reply lists is one a request takes: the names match core's lookup.
  for (const pb::BodyRegionInfo& r : reply.regions())
    EXPECT_EQ(body_region(r.name()).name, r.name());
}

TEST_F(Rpc, QueryPointErrors) {
  pb::QueryPointRequest request;
  request.set_robot("puma560");
  request.mutable_direction()->set_x(1);
  pb::QueryPointResponse response;
  expect_status(stub_->QueryPoint(context().get(), request, &response),
                grpc::StatusCode::INVALID_ARGUMENT, "configurations: at least one is needed");
  add_q(request, {0, 0, 0, 0, 0, 0});
  add_q(request, {0, 0, 0, 0, 0});
  expect_status(stub_->QueryPoint(context().get(), request, &response),
                grpc::StatusCode::INVALID_ARGUMENT,
                "configurations[1]: q has 5 values but the robot has 6 joints");
  for (int i = 0; i < 5; ++i) add_q(request, {0, 0, 0, 0, 0, 0});
  expect_status(stub_->QueryPoint(context().get(), request, &response),
                grpc::StatusCode::RESOURCE_EXHAUSTED,
                "configurations: 7 given, more than the limit 5 (--max-batch)");
  request.clear_configurations();
  add_q(request, {0, 0, 0, 0, 0, 0});
  request.mutable_direction()->set_x(0);
  expect_status(stub_->QueryPoint(context().get(), request, &response),
                grpc::StatusCode::INVALID_ARGUMENT, "u");
  request.mutable_direction()->set_x(1);
  request.add_regions("tail");
  expect_status(stub_->QueryPoint(context().get(), request, &response),
                grpc::StatusCode::INVALID_ARGUMENT, "tail");
  request.clear_regions();
  request.set_robot("nobody");
  expect_status(stub_->QueryPoint(context().get(), request, &response), grpc::StatusCode::NOT_FOUND,
                "robot 'nobody' does not exist");

  // A method that needs six joints on a two-joint robot: FAILED_PRECONDITION.
  pb::RegisterRobotRequest reg;
  reg.set_name("planar_query");
  reg.set_urdf(kPlanarUrdf);
  pb::RegisterRobotResponse registered;
  ASSERT_TRUE(stub_->RegisterRobot(context().get(), reg, &registered).ok());
  request.set_robot("planar_query");
  request.clear_configurations();
  add_q(request, {0.1, 0.2});
  request.mutable_payload()->set_mass_kg(1);
  request.set_method(pb::UPDATE_METHOD_SCHUR);
  expect_status(stub_->QueryPoint(context().get(), request, &response),
                grpc::StatusCode::FAILED_PRECONDITION, "needs n >= 6 joints");
}

// The planar arm with a finger on l2 held by an override; limits checked on QueryPoint.
TEST_F(Rpc, HeldJointsLimitsAndVelocityLimitsOverTheApi) {
  pb::RegisterRobotRequest reg;
  reg.set_name("planar_finger");
  reg.set_urdf(kPlanarFingerUrdf);
  reg.set_tip_link("l2");
  pb::JointOverride* held = reg.add_overrides();
  held->set_joint("finger_joint");
  held->set_held_position_rad(0.5);
  pb::RegisterRobotResponse registered;
  ASSERT_TRUE(stub_->RegisterRobot(context().get(), reg, &registered).ok());
  ASSERT_EQ(registered.robot().warnings_size(), 1);
  EXPECT_EQ(registered.robot().warnings(0),
            "bodies off the base-to-tip path are merged rigidly into the chain with their joints "
            "held: joints 'finger_joint' = 0.5; links 'finger'; --hold JOINT=VALUE sets a held "
            "position (rad, m if prismatic)");
  pb::GetRobotRequest get;
  get.set_robot("planar_finger");
  pb::GetRobotResponse got;
  ASSERT_TRUE(stub_->GetRobot(context().get(), get, &got).ok());
  ASSERT_EQ(got.robot().overrides_size(), 1);
  EXPECT_EQ(got.robot().overrides(0).joint(), "finger_joint");
  EXPECT_EQ(got.robot().overrides(0).held_position_rad(), 0.5);
  EXPECT_FALSE(got.robot().overrides(0).has_velocity_limit_radps());

  held->set_joint("j1");
  reg.set_name("planar_finger_bad");
  expect_status(stub_->RegisterRobot(context().get(), reg, &registered),
                grpc::StatusCode::INVALID_ARGUMENT,
                "held position for joint 'j1': it is on the chain from base to tip");

  pb::QueryPointRequest query;
  query.set_robot("planar_finger");
  query.mutable_direction()->set_x(1);
  add_q(query, {0.1, 0.2});
  add_q(query, {3.5, 0});
  pb::QueryPointResponse response;
  expect_status(stub_->QueryPoint(context().get(), query, &response),
                grpc::StatusCode::INVALID_ARGUMENT,
                "configurations[1]: q[0] = 3.5 is outside the limits [-3, 3] rad of joint 'j1'");

  // No velocity limit on j2: it registers, and QueryPoint says what is missing.
  std::string slow = kPlanarUrdf;
  slow.replace(slow.find("velocity='2'"), 12, "velocity='0'");
  pb::RegisterRobotRequest no_velocity;
  no_velocity.set_name("planar_no_velocity");
  no_velocity.set_urdf(slow);
  ASSERT_TRUE(stub_->RegisterRobot(context().get(), no_velocity, &registered).ok());
  query.set_robot("planar_no_velocity");
  query.clear_configurations();
  add_q(query, {0.1, 0.2});
  expect_status(stub_->QueryPoint(context().get(), query, &response),
                grpc::StatusCode::INVALID_ARGUMENT,
                "velocity limits are needed here, but 1 joint has none: 'j2' (<limit "
                "velocity=\"0\">); give one per joint with --velocity-limit JOINT=V");
}

TEST_F(Rpc, BuildMapLimits) {
  expect_status(build(*stub_, "puma560", small_map(50001)).status,
                grpc::StatusCode::RESOURCE_EXHAUSTED,
                "samples = 50001 is more than the limit max_samples = 50000 (--max-samples)");
  pb::MapParameters bad = small_map();
  bad.set_cuboid_side_m(-1);
  expect_status(build(*stub_, "puma560", bad).status, grpc::StatusCode::INVALID_ARGUMENT,
                "cuboid_side_m");
  expect_status(build(*stub_, "nobody", small_map()).status, grpc::StatusCode::NOT_FOUND, "nobody");
}

TEST_F(Rpc, HealthAndTheLogLine) {
  EXPECT_EQ(server_->health_status(), health::HealthCheckResponse::SERVING);
  EXPECT_EQ(server_->health_status("safetymap.v1.SafetyMap"), health::HealthCheckResponse::SERVING);
  auto s = health::Health::NewStub(server_->channel());
  health::HealthCheckRequest request;
  request.set_service("no.such.Service");
  health::HealthCheckResponse response;
  EXPECT_EQ(s->Check(context().get(), request, &response).error_code(),
            grpc::StatusCode::NOT_FOUND);

  pb::GetRobotRequest get;
  get.set_robot("logged_robot");
  pb::GetRobotResponse robot;
  grpc::ClientContext c;
  c.AddMetadata("x-request-id", "req-42");
  EXPECT_FALSE(stub_->GetRobot(&c, get, &robot).ok());
  const std::string log = server_->log();
  EXPECT_THAT(log, HasSubstr("call method=GetRobot peer=ipv4:127.0.0.1:"));
  EXPECT_THAT(log, HasSubstr("status=NOT_FOUND latency_ms="));
  EXPECT_THAT(
      log,
      HasSubstr("request_id=req-42 role=- token=- message=\"robot 'logged_robot' does not exist"));
}

}  // namespace
}  // namespace safetymap::testing
