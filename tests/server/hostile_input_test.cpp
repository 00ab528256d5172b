// Hostile input against the real server. Every call is refused with a clear status
// (INVALID_ARGUMENT, NOT_FOUND or RESOURCE_EXHAUSTED, never UNKNOWN or INTERNAL) whose message
// names the field at fault; after each the server is SERVING and the database unchanged (the
// robots and maps listings, with content hashes and checksums, are equal to those before). On
// SQLite; the tests whose requests reach the store also on PostgreSQL (one server per backend).
#include <cmath>
#include <limits>
#include <map>
#include <set>

#include <gmock/gmock.h>

#include "rpc_call.hpp"
#include "server_harness.hpp"
#include "tests/storage/backends.hpp"
#include "urdf_text.hpp"

namespace safetymap::testing {
namespace {

using google::protobuf::Descriptor;
using google::protobuf::FieldDescriptor;
using google::protobuf::Message;
using ::testing::HasSubstr;

// Valid requests with every numeric field non-zero, so that each is present on the wire. The
// map of base_params() is built before the tests and the planar robot registered, so that every
// base request is accepted without changing the database (build and register answer from the
// store).
pb::Vec3 vec(double x, double y, double z) {
  pb::Vec3 v;
  v.set_x(x);
  v.set_y(y);
  v.set_z(z);
  return v;
}

pb::MapParameters base_params() {
  pb::MapParameters p;
  p.set_cuboid_side_m(0.3);
  p.set_samples(1500);
  p.set_seed(7);
  *p.add_directions() = vec(1, 0.5, 0.25);
  *p.add_directions() = vec(-0.2, 1, -0.3);
  *p.mutable_reference_point_m() = vec(0.01, 0.02, 0.05);
  *p.mutable_bounds_m()->mutable_min_m() = vec(-3, -3, -2);
  *p.mutable_bounds_m()->mutable_max_m() = vec(3, 3, 4);
  return p;
}

pb::Payload base_payload() {
  pb::Payload payload;
  payload.set_mass_kg(2);
  *payload.mutable_com_m() = vec(0.05, 0.01, 0.015);
  pb::Inertia* I = payload.mutable_inertia_kgm2();
  I->set_ixx(0.2);
  I->set_iyy(0.3);
  I->set_izz(0.4);
  I->set_ixy(0.01);
  I->set_ixz(0.02);
  I->set_iyz(0.03);
  return payload;
}

// The payload with one of its four shapes (every double of the shapes' oneof is then set by one
// of the base requests) and the leading point's contact.
enum class ShapeKind { kBox, kCylinder, kSphere, kHull };

pb::Payload base_payload(ShapeKind kind) {
  pb::Payload payload = base_payload();
  pb::PayloadShape* shape = payload.mutable_shape();
  switch (kind) {
    case ShapeKind::kBox:
      *shape->mutable_box()->mutable_centre_m() = vec(0.01, 0.005, 0.08);
      *shape->mutable_box()->mutable_half_extents_m() = vec(0.04, 0.03, 0.06);
      *shape->mutable_box()->mutable_rpy_rad() = vec(0.1, -0.2, 0.3);
      break;
    case ShapeKind::kCylinder:
      *shape->mutable_cylinder()->mutable_centre_m() = vec(0.01, 0.02, 0.1);
      *shape->mutable_cylinder()->mutable_axis() = vec(0.05, 0.1, 1.0);
      shape->mutable_cylinder()->set_radius_m(0.03);
      shape->mutable_cylinder()->set_half_length_m(0.05);
      break;
    case ShapeKind::kSphere:
      *shape->mutable_sphere()->mutable_centre_m() = vec(0.02, 0.01, 0.1);
      shape->mutable_sphere()->set_radius_m(0.04);
      break;
    case ShapeKind::kHull:
      *shape->mutable_hull()->add_points_m() = vec(0.01, 0.02, 0.05);
      *shape->mutable_hull()->add_points_m() = vec(0.05, -0.01, 0.1);
      break;
  }
  payload.mutable_leading_contact()->set_location("sternum");
  payload.mutable_leading_contact()->set_area_cm2(2.0);
  return payload;
}

pb::PointOfInterest base_point() {
  pb::PointOfInterest point;
  point.set_name("tool");
  *point.mutable_position_m() = vec(0.01, 0.02, 0.1);
  point.mutable_contact()->set_location("palm_dominant");
  point.mutable_contact()->set_area_cm2(1.5);
  return point;
}

pb::RegisterRobotRequest base_register() {
  pb::RegisterRobotRequest r;
  r.set_name("planar_hostile");
  r.set_urdf(kPlanarFingerUrdf);
  r.set_tip_link("l2");
  for (const auto& [joint, velocity, armature] :
       {std::tuple{"j1", 1.5, 0.01}, std::tuple{"j2", 2.5, 0.02}}) {
    pb::JointOverride* o = r.add_overrides();
    o->set_joint(joint);
    o->set_velocity_limit_radps(velocity);
    o->set_armature_kgm2(armature);
    o->set_acceleration_limit_radps2(2 * velocity);
  }
  pb::JointOverride* held = r.add_overrides();
  held->set_joint("finger_joint");
  held->set_held_position_rad(0.25);
  pb::LinkCapsule* capsule = r.add_link_capsules();
  capsule->set_link("l1");
  capsule->set_radius_m(0.05);
  for (const double v : {0.0, 0.0, 0.0, 0.1, 0.0, 0.0}) capsule->add_segment_m(v);
  return r;
}

// The planar arm with a collision mesh on l2 and the hull that the CLI would send for it (a
// 10 cm cube, kept as if grown): every number of LinkHull.
pb::RegisterRobotRequest base_register_with_hull() {
  pb::RegisterRobotRequest r = base_register();
  r.set_name("planar_hostile_mesh");
  std::string urdf = kPlanarFingerUrdf;
  const std::size_t l2 = urdf.find("<link name='l2'>");
  const std::size_t close = urdf.find("</link>", l2);
  urdf.insert(close, "<collision><geometry><mesh filename='l2.stl'/></geometry></collision>");
  r.set_urdf(urdf);
  pb::LinkHull* hull = r.add_link_hulls();
  hull->set_link("l2");
  hull->set_collision(0);
  hull->set_path("l2.stl");
  for (const double x : {0.0, 0.1}) {
    for (const double y : {-0.05, 0.05}) {
      for (const double z : {-0.05, 0.05}) {
        for (const double v : {x, y, z}) hull->add_vertices_m(v);
      }
    }
  }
  hull->set_mesh_hull_vertices(8);
  hull->set_growth_m(0.002);
  hull->set_volume_ratio(1.1);
  return r;
}

pb::BuildMapRequest base_build() {
  pb::BuildMapRequest r;
  r.set_robot("puma560");
  *r.mutable_params() = base_params();
  return r;
}

pb::MapSelector base_lookup() {
  pb::MapSelector selector;
  selector.mutable_lookup()->set_robot("puma560");
  *selector.mutable_lookup()->mutable_params() = base_params();
  return selector;
}

pb::GetMapRequest base_get_map() {
  pb::GetMapRequest r;
  *r.mutable_map() = base_lookup();
  r.add_cuboids(0);
  r.add_directions(1);
  r.add_regions("chest");
  return r;
}

pb::UpdatePayloadRequest base_update_payload(ShapeKind shape = ShapeKind::kBox) {
  pb::UpdatePayloadRequest r;
  *r.mutable_map() = base_lookup();
  *r.mutable_payload() = base_payload(shape);
  *r.add_points() = base_point();
  r.add_cuboids(0);
  r.add_directions(0);
  r.add_regions("hand_fingers");
  r.set_velocities(true);
  return r;
}

pb::QueryPointRequest base_query(ShapeKind shape = ShapeKind::kCylinder) {
  pb::QueryPointRequest r;
  r.set_robot("puma560");
  const std::vector<double> q = {0.3, 0.8, -1.2, 0.4, 0.9, 0.2};
  r.add_configurations()->mutable_joint_positions_rad()->Add(q.begin(), q.end());
  *r.mutable_direction() = vec(1, 0.2, 0.1);
  *r.mutable_axis() = vec(0.1, 0.2, 1);
  *r.mutable_payload() = base_payload(shape);
  *r.add_points() = base_point();
  r.add_regions("hand_fingers");
  const std::vector<double> qd = {0.1, 0.2, -0.1, 0.3, 0.1, 0.2};
  r.mutable_joint_velocities_radps()->Add(qd.begin(), qd.end());
  return r;
}

// A trajectory with joint velocities given at every waypoint, so that every double is set.
pb::CheckTrajectoryRequest base_trajectory(ShapeKind shape = ShapeKind::kCylinder) {
  pb::CheckTrajectoryRequest r;
  r.set_robot("puma560");
  for (int k = 0; k < 2; ++k) {
    pb::TrajectoryWaypoint* w = r.add_waypoints();
    w->set_t_s(0.5 + k);
    const std::vector<double> q = {0.3 + 0.1 * k, 0.8, -1.2, 0.4, 0.9, 0.2};
    w->mutable_joint_positions_rad()->Add(q.begin(), q.end());
    const std::vector<double> qd = {0.1, 0.2, -0.1, 0.3, 0.1, 0.2};
    w->mutable_joint_velocities_radps()->Add(qd.begin(), qd.end());
  }
  *r.mutable_payload() = base_payload(shape);
  pb::TrajectoryPoint* point = r.add_points();
  *point->mutable_point() = base_point();
  point->add_regions("chest");
  r.add_regions("hand_fingers");
  r.set_resolution(2);
  // The time-optimal timing's doubles (not used by the default timing).
  r.set_output_period_s(0.01);
  r.set_acceleration_limit_all_radps2(4.0);
  pb::JointAccelerationLimit* limit = r.add_acceleration_limits();
  limit->set_joint("joint1");
  limit->set_limit_radps2(3.0);
  for (int j = 0; j < 6; ++j) r.add_joint_acceleration_limits_radps2(5.0);
  return r;
}

pb::SpeedLimitRequest base_speed_limit(ShapeKind shape = ShapeKind::kCylinder) {
  pb::SpeedLimitRequest r;
  const pb::CheckTrajectoryRequest t = base_trajectory(shape);
  pb::SpeedLimitSetup* setup = r.mutable_setup();
  setup->set_robot(t.robot());
  *setup->mutable_payload() = t.payload();
  *setup->mutable_points() = t.points();
  *setup->mutable_regions() = t.regions();
  r.set_sequence(7);
  *r.mutable_joint_positions_rad() = t.waypoints(0).joint_positions_rad();
  *r.mutable_joint_velocities_radps() = t.waypoints(0).joint_velocities_radps();
  return r;
}

pb::GetRobotRequest get_robot(const std::string& robot) {
  pb::GetRobotRequest r;
  r.set_robot(robot);
  return r;
}

// A double inside a request: the fields (and repeated indices, -1 for singular) leading to it.
using FieldPath = std::vector<std::pair<const FieldDescriptor*, int>>;

std::string path_name(const FieldPath& path) {
  std::string name;
  for (const auto& [field, index] : path) {
    name += (name.empty() ? "" : ".") + field->name();
    if (index >= 0) name += "[" + std::to_string(index) + "]";
  }
  return name;
}

// Every double present in `m`, found by reflection.
void present_doubles(const Message& m, FieldPath& prefix, std::vector<FieldPath>& out) {
  const auto* reflection = m.GetReflection();
  std::vector<const FieldDescriptor*> fields;
  reflection->ListFields(m, &fields);
  for (const FieldDescriptor* f : fields) {
    const int n = f->is_repeated() ? reflection->FieldSize(m, f) : 1;
    for (int i = 0; i < n; ++i) {
      prefix.emplace_back(f, f->is_repeated() ? i : -1);
      if (f->cpp_type() == FieldDescriptor::CPPTYPE_DOUBLE) {
        out.push_back(prefix);
      } else if (f->cpp_type() == FieldDescriptor::CPPTYPE_MESSAGE) {
        present_doubles(f->is_repeated() ? reflection->GetRepeatedMessage(m, f, i)
                                         : reflection->GetMessage(m, f),
                        prefix, out);
      }
      prefix.pop_back();
    }
  }
}

// Every double the schema of `d` declares, as a path with index 0 for repeated fields.
void declared_doubles(const Descriptor* d, const std::string& prefix, std::set<std::string>& out) {
  for (int i = 0; i < d->field_count(); ++i) {
    const FieldDescriptor* f = d->field(i);
    const std::string name =
        (prefix.empty() ? "" : prefix + ".") + f->name() + (f->is_repeated() ? "[0]" : "");
    if (f->cpp_type() == FieldDescriptor::CPPTYPE_DOUBLE) out.insert(name);
    if (f->cpp_type() == FieldDescriptor::CPPTYPE_MESSAGE)
      declared_doubles(f->message_type(), name, out);
  }
}

void set_double(Message& m, const FieldPath& path, double value) {
  Message* current = &m;
  for (std::size_t k = 0; k + 1 < path.size(); ++k) {
    const auto [field, index] = path[k];
    const auto* r = current->GetReflection();
    current = index < 0 ? r->MutableMessage(current, field)
                        : r->MutableRepeatedMessage(current, field, index);
  }
  const auto [field, index] = path.back();
  if (index < 0) {
    current->GetReflection()->SetDouble(current, field, value);
  } else {
    current->GetReflection()->SetRepeatedDouble(current, field, index, value);
  }
}

// One server per backend (SQLite and PostgreSQL) for the whole suite, started on first use.
class Hostile : public ::testing::TestWithParam<storage::test::BackendKind> {
 protected:
  struct Shared {
    std::unique_ptr<storage::test::BackendDatabase> db;
    TempDir dir;
    std::unique_ptr<ServerProcess> server;
    std::string before;  // the snapshot every test must leave unchanged
  };
  static void SetUpTestSuite() { shared_ = new std::map<storage::test::BackendKind, Shared>; }
  static void TearDownTestSuite() {
    delete shared_;
    shared_ = nullptr;
  }
  void SetUp() override {
    auto [it, fresh] = shared_->try_emplace(GetParam());
    Shared& shared = it->second;
    if (fresh) {
      shared.db = storage::test::make_database(GetParam());
      shared.server = std::make_unique<ServerProcess>(
          shared.dir, shared.db->spec(), std::vector<std::string>{"--max-samples", "50000"});
      auto stub = shared.server->stub();
      if (call(*stub, base_register()).ok() && call(*stub, base_build()).ok()) {
        shared.before = snapshot(*stub);
      }
    }
    ASSERT_FALSE(shared.before.empty()) << "the base robot and map are missing";
    server_ = shared.server.get();
    before_ = &shared.before;
    stub_ = server_->stub();
  }
  void TearDown() override {
    if (before_ != nullptr) {
      EXPECT_EQ(snapshot(*stub_), *before_);
    }
  }

  // The robots and maps with their content hashes and checksums.
  static std::string snapshot(pb::SafetyMap::Stub& stub) {
    pb::ListRobotsResponse robots;
    pb::ListMapsResponse maps;
    const grpc::Status a = stub.ListRobots(context().get(), {}, &robots);
    const grpc::Status b = stub.ListMaps(context().get(), {}, &maps);
    if (!a.ok() || !b.ok()) return "listing failed: " + a.error_message() + b.error_message();
    return robots.ShortDebugString() + "\n" + maps.ShortDebugString();
  }

  // The request is refused with `code` and a message containing `part`; the server is fine.
  void expect_refused(const std::string& label, const Message& request, grpc::StatusCode code,
                      const std::string& part) {
    SCOPED_TRACE(label);
    const grpc::Status status = call(*stub_, request);
    EXPECT_EQ(status.error_code(), code) << status.error_message();
    EXPECT_NE(status.error_code(), grpc::StatusCode::UNKNOWN);
    EXPECT_NE(status.error_code(), grpc::StatusCode::INTERNAL);
    EXPECT_FALSE(status.error_message().empty());
    EXPECT_THAT(status.error_message(), HasSubstr(part));
    ASSERT_EQ(server_->health_status(), health::HealthCheckResponse::SERVING) << server_->log();
    EXPECT_EQ(snapshot(*stub_), *before_);
  }

  void expect_invalid(const std::string& label, const Message& request, const std::string& part) {
    expect_refused(label, request, grpc::StatusCode::INVALID_ARGUMENT, part);
  }

  pb::RegisterRobotRequest robot_with_urdf(std::string urdf) const {
    pb::RegisterRobotRequest r;
    r.set_name("hostile");
    r.set_urdf(std::move(urdf));
    return r;
  }

  static std::map<storage::test::BackendKind, Shared>* shared_;
  ServerProcess* server_ = nullptr;
  const std::string* before_ = nullptr;
  std::unique_ptr<pb::SafetyMap::Stub> stub_;
};

std::map<storage::test::BackendKind, Hostile::Shared>* Hostile::shared_ = nullptr;
SAFETYMAP_ON_EVERY_BACKEND(Hostile);

std::vector<std::unique_ptr<Message>> base_requests() {
  std::vector<std::unique_ptr<Message>> out;
  out.push_back(std::make_unique<pb::RegisterRobotRequest>(base_register()));
  out.push_back(std::make_unique<pb::BuildMapRequest>(base_build()));
  out.push_back(std::make_unique<pb::GetMapRequest>(base_get_map()));
  for (const ShapeKind shape :
       {ShapeKind::kBox, ShapeKind::kCylinder, ShapeKind::kSphere, ShapeKind::kHull}) {
    out.push_back(std::make_unique<pb::UpdatePayloadRequest>(base_update_payload(shape)));
    out.push_back(std::make_unique<pb::QueryPointRequest>(base_query(shape)));
    out.push_back(std::make_unique<pb::CheckTrajectoryRequest>(base_trajectory(shape)));
    out.push_back(std::make_unique<pb::SpeedLimitRequest>(base_speed_limit(shape)));
  }
  return out;
}

TEST_P(Hostile, TheBaseRequestsAreAcceptedWithoutChangingTheDatabase) {
  for (const auto& request : base_requests()) {
    const grpc::Status status = call(*stub_, *request);
    EXPECT_TRUE(status.ok()) << request->GetTypeName() << ": " << status.error_message();
  }
}

// Request validation alone (refused before the database is written or a robot looked up by
// content): on SQLite only. The tests that reach the store run on both backends.
class HostileRequests : public Hostile {};
INSTANTIATE_TEST_SUITE_P(Backends, HostileRequests,
                         ::testing::Values(storage::test::BackendKind::kSqlite),
                         storage::test::backend_name);

TEST_P(HostileRequests, NanAndInfinityInEveryNumericField) {
  const double inf = std::numeric_limits<double>::infinity();
  const std::vector<std::pair<double, std::string>> values = {
      {std::nan(""), "nan"}, {inf, "inf"}, {-inf, "-inf"}};
  int calls = 0;
  // Every double the schema declares is exercised: the base requests of a type set them all
  // (one per branch of the payload shape's oneof).
  std::map<std::string, std::set<std::string>> declared, covered;
  std::vector<std::unique_ptr<Message>> bases = base_requests();
  bases.push_back(std::make_unique<pb::RegisterRobotRequest>(base_register_with_hull()));
  for (const auto& base : bases) {
    std::vector<FieldPath> paths;
    FieldPath prefix;
    present_doubles(*base, prefix, paths);
    declared_doubles(base->GetDescriptor(), "", declared[base->GetTypeName()]);
    for (const FieldPath& path : paths) {
      FieldPath first = path;
      for (auto& step : first) step.second = step.second < 0 ? -1 : 0;
      covered[base->GetTypeName()].insert(path_name(first));
    }
    for (const FieldPath& path : paths) {
      for (const auto& [value, text] : values) {
        std::unique_ptr<Message> request(base->New());
        request->CopyFrom(*base);
        set_double(*request, path, value);
        const std::string name = path_name(path);
        expect_invalid(base->GetTypeName() + " " + name + " = " + text, *request,
                       name + " = " + text + " must be finite");
        ++calls;
      }
    }
  }
  for (const auto& [type, names] : declared) {
    for (const std::string& name : names) {
      // The map selector's map_id branch holds no double; its lookup branch is covered.
      EXPECT_TRUE(covered[type].count(name)) << type << " never sets " << name;
    }
  }
  EXPECT_GT(calls, 200);
}

TEST_P(HostileRequests, ZeroTinyAndNonUnitVectors) {
  pb::QueryPointRequest q = base_query();
  *q.mutable_direction() = vec(0, 0, 0);
  expect_invalid("zero direction", q, "direction = (0, 0, 0) must be a finite non-zero vector");
  *q.mutable_direction() = vec(1e-300, 0, 0);
  expect_invalid("tiny direction", q, "direction = (1e-300, 0, 0)");
  q = base_query();
  *q.mutable_axis() = vec(0, 0, 0);
  expect_invalid("zero axis", q, "axis = (0, 0, 0)");
  q = base_query();
  q.clear_direction();
  expect_invalid("no direction", q, "direction: required");

  pb::BuildMapRequest b = base_build();
  *b.mutable_params()->mutable_directions(1) = vec(0, 0, 0);
  expect_invalid("zero map direction", b, "directions[1] = (0, 0, 0)");

  // A non-unit direction is normalised: the answer equals that of the unit vector.
  auto tip_mass = [&](const pb::Vec3& u) {
    pb::QueryPointRequest request = base_query();
    *request.mutable_direction() = u;
    pb::QueryPointResponse response;
    EXPECT_TRUE(stub_->QueryPoint(context().get(), request, &response).ok());
    return response.results(0).tip().reflected_mass().mass_kg();
  };
  const double norm = std::sqrt(1 + 0.04 + 0.01);
  const double unit = tip_mass(vec(1 / norm, 0.2 / norm, 0.1 / norm));
  EXPECT_NEAR(tip_mass(vec(1e3, 200, 100)), unit, 1e-12 * unit);
  // Components near the largest double: the norm must not overflow.
  EXPECT_NEAR(tip_mass(vec(1e300, 2e299, 1e299)), unit, 1e-12 * unit);
}

TEST_P(HostileRequests, NegativeZeroAndHugeMassesAndNonPsdInertia) {
  for (const double mass : {-1.0, 0.0, -1e300}) {
    pb::QueryPointRequest q = base_query();
    q.mutable_payload()->set_mass_kg(mass);
    expect_invalid("payload mass " + std::to_string(mass), q, "payload.mass_kg");
    pb::UpdatePayloadRequest u = base_update_payload();
    u.mutable_payload()->set_mass_kg(mass);
    expect_invalid("payload-map mass " + std::to_string(mass), u, "payload.mass_kg");
  }
  pb::QueryPointRequest q = base_query();
  q.mutable_payload()->set_mass_kg(1e300);
  expect_invalid("huge payload mass", q, "payload.mass_kg = 1e+300");
  // Magnitudes whose products would overflow to infinite masses that look like results.
  q = base_query();
  *q.mutable_payload()->mutable_com_m() = vec(1e10, 0, 0);
  expect_invalid("far centre of mass", q, "payload.com_m is more than 1e+03 m from the tip");
  q = base_query();
  q.mutable_payload()->mutable_inertia_kgm2()->set_izz(1e308);
  expect_invalid("huge inertia", q, "payload.inertia_kgm2 has an entry beyond 1e+09");
  q = base_query();
  *q.mutable_points(0)->mutable_position_m() = vec(0, 1e300, 0);
  expect_invalid("far point", q, "points[0] ('tool') is more than 1e+03 m from the tip");
  q = base_query();
  q.mutable_payload()->mutable_inertia_kgm2()->set_ixx(-1);
  expect_invalid("negative moment", q, "payload.inertia_kgm2 is not positive semi-definite");
  q = base_query();
  q.mutable_payload()->mutable_inertia_kgm2()->set_ixy(5);
  expect_invalid("large product", q, "payload.inertia_kgm2 is not positive semi-definite");
  pb::UpdatePayloadRequest u = base_update_payload();
  u.clear_payload();
  expect_invalid("no payload", u, "payload: required");

  auto robot_with_link = [&](const std::string& link_inside) {
    return robot_with_urdf("<robot name='m'><link name='a'/><link name='b'>" + link_inside +
                           "</link>" + urdf_joint("j", "a", "b") + "</robot>");
  };
  expect_invalid("negative link mass",
                 robot_with_link("<inertial><mass value='-1'/><inertia ixx='1' ixy='0' ixz='0' "
                                 "iyy='1' iyz='0' izz='1'/></inertial>"),
                 "link 'b': mass -1 must be non-negative");
  expect_invalid("huge link mass",
                 robot_with_link("<inertial><mass value='1e300'/><inertia ixx='1' ixy='0' ixz='0' "
                                 "iyy='1' iyz='0' izz='1'/></inertial>"),
                 "link 'b': mass 1e+300");
  expect_invalid("far joint origin",
                 robot_with_urdf("<robot name='m'><link name='a'/>" + urdf_link("b") +
                                 "<joint name='j' type='revolute'><parent link='a'/><child "
                                 "link='b'/><origin xyz='1e300 0 0'/>"
                                 "<axis xyz='0 0 1'/><limit lower='-1' upper='1' effort='1' "
                                 "velocity='1'/></joint></robot>"),
                 "joint 'j': origin (1e+300, 0, 0) is more than 1e+03 m away");
  expect_invalid("non-PSD link inertia",
                 robot_with_link("<inertial><mass value='1'/><inertia ixx='1' ixy='5' ixz='0' "
                                 "iyy='1' iyz='0' izz='1'/></inertial>"),
                 "link 'b': inertia is not positive semi-definite");
  expect_invalid("NaN link mass",
                 robot_with_link("<inertial><mass value='nan'/><inertia ixx='1' ixy='0' ixz='0' "
                                 "iyy='1' iyz='0' izz='1'/></inertial>"),
                 "mass");
  expect_invalid("infinite inertia",
                 robot_with_link("<inertial><mass value='1'/><inertia ixx='inf' ixy='0' ixz='0' "
                                 "iyy='1' iyz='0' izz='1'/></inertial>"),
                 "inertia");
}

TEST_P(HostileRequests, IntegersAndEnumsOutOfRange) {
  pb::BuildMapRequest b = base_build();
  b.mutable_params()->set_samples(-1);
  expect_invalid("negative samples", b, "samples = -1");
  b.mutable_params()->set_samples(0);
  expect_invalid("zero samples", b, "samples = 0");
  b.mutable_params()->set_samples(std::numeric_limits<std::int64_t>::max());
  expect_refused("huge samples", b, grpc::StatusCode::RESOURCE_EXHAUSTED, "(--max-samples)");
  b = base_build();
  b.set_threads(-1);
  expect_invalid("negative threads", b, "threads = -1");
  b = base_build();
  b.mutable_params()->set_cuboid_side_m(-0.25);
  expect_invalid("negative side", b, "cuboid_side_m = -0.25");
  b.mutable_params()->set_cuboid_side_m(0);
  expect_invalid("zero side", b, "cuboid_side_m = 0");
  b.mutable_params()->set_cuboid_side_m(1e-300);  // cell indices beyond 32 bits
  expect_invalid("tiny side", b, "cuboid_side_m = 1e-300");
  b = base_build();
  *b.mutable_params()->mutable_reference_point_m() = vec(1e300, 0, 0);
  expect_invalid("far reference point", b,
                 "reference_point_m = (1e+300, 0, 0) is more than 1e+03 m");
  b = base_build();
  *b.mutable_params()->mutable_bounds_m()->mutable_min_m() = vec(4, 4, 4);
  expect_invalid("inverted bounds", b, "bounds: min (4, 4, 4) must be finite and below max");
  b = base_build();
  for (int i = 0; i < 65; ++i) *b.mutable_params()->add_directions() = vec(1, 0, 0);
  expect_refused("too many directions", b, grpc::StatusCode::RESOURCE_EXHAUSTED,
                 "(--max-directions)");

  pb::GetMapRequest g = base_get_map();
  g.set_cuboids(0, -1);
  expect_invalid("negative cuboid", g, "cuboids[0] = -1 does not exist");
  g.set_cuboids(0, std::numeric_limits<std::int32_t>::max());
  expect_invalid("huge cuboid", g, "cuboids[0] = 2147483647 does not exist");
  g = base_get_map();
  g.set_directions(0, 2);
  expect_invalid("direction index", g, "directions[0] = 2 does not exist");
  g = base_get_map();
  g.set_contact(static_cast<pb::ContactType>(99));
  expect_invalid("contact enum", g, "contact: unknown value 99");
  pb::UpdatePayloadRequest u = base_update_payload();
  u.set_cuboids(0, -7);
  expect_invalid("payload cuboid", u, "-7");
  pb::QueryPointRequest q = base_query();
  q.set_method(static_cast<pb::UpdateMethod>(-3));
  expect_invalid("method enum", q, "method: unknown value -3");
  q = base_query();
  q.mutable_configurations(0)->mutable_joint_positions_rad()->RemoveLast();
  expect_invalid("five joint values", q, "configurations[0]");
  q = base_query();
  q.clear_configurations();
  expect_invalid("no configuration", q, "configurations: at least one");
}

TEST_P(HostileRequests, BrokenUrdfs) {
  const std::string a = urdf_link("a"), b = urdf_link("b");
  expect_invalid("cycle",
                 robot_with_urdf("<robot name='c'>" + a + b + urdf_joint("ab", "a", "b") +
                                 urdf_joint("ba", "b", "a") + "</robot>"),
                 "URDF");
  expect_invalid(
      "missing child link",
      robot_with_urdf("<robot name='c'>" + a + urdf_joint("j", "a", "nowhere") + "</robot>"),
      "nowhere");
  expect_invalid(
      "missing parent link",
      robot_with_urdf("<robot name='c'>" + b + urdf_joint("j", "nowhere", "b") + "</robot>"),
      "nowhere");
  expect_invalid(
      "duplicate link",
      robot_with_urdf("<robot name='c'>" + a + a + b + urdf_joint("j", "a", "b") + "</robot>"),
      "'a'");
  expect_invalid(
      "duplicate joint",
      robot_with_urdf("<robot name='c'>" + a + b + urdf_link("c") + urdf_joint("j", "a", "b") +
                      urdf_joint("j", "b", "c") + "</robot>"),
      "'j'");
  expect_invalid("no joints", robot_with_urdf("<robot name='c'>" + a + "</robot>"),
                 "no movable joint");
  expect_invalid("no links", robot_with_urdf("<robot name='c'/>"), "URDF");
  expect_invalid(
      "zero axis",
      robot_with_urdf(
          "<robot name='c'>" + a + b +
          "<joint name='j' type='revolute'><parent link='a'/><child link='b'/><axis xyz='0 0 0'/>"
          "<limit lower='-1' upper='1' effort='1' velocity='1'/></joint></robot>"),
      "axis");
  expect_invalid("NaN origin",
                 robot_with_urdf("<robot name='c'>" + a + b +
                                 "<joint name='j' type='revolute'><parent link='a'/><child "
                                 "link='b'/><origin xyz='nan 0 0'/>"
                                 "<axis xyz='0 0 1'/><limit lower='-1' upper='1' effort='1' "
                                 "velocity='1'/></joint></robot>"),
                 "j");
  expect_invalid(
      "inverted joint limits",
      robot_with_urdf(
          "<robot name='c'>" + a + b +
          "<joint name='j' type='revolute'><parent link='a'/><child link='b'/><axis xyz='0 0 1'/>"
          "<limit lower='1' upper='-1' effort='1' velocity='1'/></joint></robot>"),
      "joint 'j'");
  expect_invalid("a NUL byte", robot_with_urdf("<robot name='c'>" + a + std::string(1, '\0')),
                 "the URDF has a NUL byte at byte");
  expect_invalid("not XML", robot_with_urdf("this is not a robot"), "URDF could not be parsed");
  expect_invalid("empty", robot_with_urdf(""), "URDF could not be parsed");
  expect_invalid("unclosed", robot_with_urdf("<robot name='c'>" + a), "URDF could not be parsed");
  expect_invalid(
      "entity expansion",
      robot_with_urdf(
          "<?xml version='1.0'?><!DOCTYPE r [<!ENTITY a 'aaaaaaaaaa'><!ENTITY b '&a;&a;&a;&a;&a;"
          "&a;&a;&a;&a;&a;'><!ENTITY c '&b;&b;&b;&b;&b;&b;&b;&b;&b;&b;'>]><robot name='&c;'>" +
          a + "</robot>"),
      "the URDF has a document type declaration (<!DOCTYPE ...> at byte 21), which is refused");
  expect_invalid("external entity (XXE)",
                 robot_with_urdf("<?xml version='1.0'?>\n<!DOCTYPE robot [<!ENTITY x SYSTEM "
                                 "'file:///etc/passwd'>]><robot name='&x;'>" +
                                 a + "</robot>"),
                 "external-entity (XXE)");
  // Megabytes of text: under the byte limit it is parsed and refused, over it never parsed.
  expect_invalid("3 MB of text", robot_with_urdf(std::string(3 << 20, 'x')),
                 "URDF could not be parsed");
  expect_refused("5 MB of text", robot_with_urdf(std::string(5 << 20, 'x')),
                 grpc::StatusCode::RESOURCE_EXHAUSTED, "(--max-urdf-bytes)");
  // Deep nesting would overflow the parser's stack: refused before parsing.
  expect_refused("100 000 levels",
                 robot_with_urdf(chain_urdf(2, "revolute", nested_elements(100000))),
                 grpc::StatusCode::RESOURCE_EXHAUSTED,
                 "nests elements 100001 deep, more than the limit max_xml_depth = 64");
  expect_refused("500 000 levels, no robot", robot_with_urdf(nested_elements(500000)),
                 grpc::StatusCode::RESOURCE_EXHAUSTED, "(--max-xml-depth)");
  std::string many_links = "<robot name='many'>";
  for (int i = 0; i < 10000; ++i) many_links += "<link name='l" + std::to_string(i) + "'/>";
  expect_refused("10 000 links", robot_with_urdf(many_links + "</robot>"),
                 grpc::StatusCode::RESOURCE_EXHAUSTED,
                 "the URDF has 10000 links, more than the limit max_links = 1000 (--max-links)");
}

TEST_P(Hostile, RegistrationFields) {
  pb::RegisterRobotRequest r = base_register();
  r.set_name("");
  expect_invalid("empty name", r, "name: a robot needs a name");
  r.set_name("12345");
  expect_invalid("digits", r, "all digits");
  r.set_name(std::string(2 << 20, 'n'));
  expect_refused("2 MB name", r, grpc::StatusCode::RESOURCE_EXHAUSTED,
                 "name: 2097152 bytes, more than the limit 256 (--max-name-bytes)");
  r = base_register();
  r.set_name("other");
  r.set_base_link("nowhere");
  expect_invalid("base link", r, "base link 'nowhere' is not in the URDF");
  r = base_register();
  r.set_name("other");
  r.set_tip_link("nowhere");
  expect_invalid("tip link", r, "tip link 'nowhere' is not in the URDF");
  r = base_register();
  r.set_name("other");
  r.mutable_overrides(0)->set_joint("nowhere");
  expect_invalid("override joint", r, "override for joint 'nowhere'");
  r = base_register();
  r.set_name("other");
  r.mutable_overrides(0)->set_velocity_limit_radps(-1);
  expect_invalid("override velocity", r, "velocity limit override -1");
  r = base_register();
  r.set_name("other");
  r.mutable_overrides(1)->set_armature_kgm2(-0.5);
  expect_invalid("override armature", r, "armature override -0.5");
  r = base_register();
  r.set_name("other");
  r.mutable_overrides(1)->set_acceleration_limit_radps2(0);
  expect_invalid("override acceleration", r, "acceleration limit override 0 must be positive");
  // The same name for other content.
  r = base_register();
  r.set_urdf(chain_urdf(3));
  r.mutable_overrides()->RemoveLast();  // chain_urdf has no finger to hold
  expect_refused("name taken", r, grpc::StatusCode::ALREADY_EXISTS, "planar_hostile");
}

TEST_P(Hostile, UnknownIdsAndNames) {
  expect_refused("robot name", get_robot("nobody"), grpc::StatusCode::NOT_FOUND,
                 "robot 'nobody' does not exist");
  expect_refused("robot id", get_robot("999999"), grpc::StatusCode::NOT_FOUND,
                 "robot 999999 does not exist");
  expect_refused("huge robot id", get_robot("99999999999999999999999"), grpc::StatusCode::NOT_FOUND,
                 "robot");
  expect_invalid("no robot", get_robot(""), "robot: required");
  pb::DeleteRobotRequest d;
  d.set_robot("nobody");
  expect_refused("delete", d, grpc::StatusCode::NOT_FOUND, "robot 'nobody'");
  pb::ListMapsRequest l;
  l.set_robot("nobody");
  expect_refused("list maps", l, grpc::StatusCode::NOT_FOUND, "robot 'nobody'");
  pb::BuildMapRequest b = base_build();
  b.set_robot("nobody");
  expect_refused("build", b, grpc::StatusCode::NOT_FOUND, "robot 'nobody'");
  pb::QueryPointRequest q = base_query();
  q.set_robot("nobody");
  expect_refused("query", q, grpc::StatusCode::NOT_FOUND, "robot 'nobody'");
  for (const std::int64_t id :
       {std::int64_t{999999}, std::int64_t{-5}, std::numeric_limits<std::int64_t>::max()}) {
    pb::GetMapRequest g;
    g.mutable_map()->set_map_id(id);
    expect_refused("map " + std::to_string(id), g, grpc::StatusCode::NOT_FOUND, std::to_string(id));
    pb::UpdatePayloadRequest u = base_update_payload();
    u.mutable_map()->set_map_id(id);
    expect_refused("payload map " + std::to_string(id), u, grpc::StatusCode::NOT_FOUND,
                   std::to_string(id));
  }
  pb::GetMapRequest g;
  expect_invalid("no map selector", g, "map: give a map_id or a lookup");
  g = base_get_map();
  g.set_regions(0, "tentacle");
  expect_invalid("region", g, "tentacle");
  q = base_query();
  q.set_regions(0, "tentacle");
  expect_invalid("query region", q, "tentacle");
  q = base_query();
  q.set_regions(0, std::string(1 << 20, 'r'));
  expect_refused("1 MB region", q, grpc::StatusCode::RESOURCE_EXHAUSTED,
                 "regions[0]: 1048576 bytes");
  q = base_query();
  q.mutable_points(0)->set_name(std::string(1 << 20, 'p'));
  expect_refused("1 MB point name", q, grpc::StatusCode::RESOURCE_EXHAUSTED,
                 "points[0].name: 1048576 bytes");
}

}  // namespace
}  // namespace safetymap::testing
