#include "load/workloads.hpp"

#include <cmath>
#include <cstdio>
#include <numbers>
#include <random>
#include <stdexcept>

#include "rpc/convert.hpp"
#include "rpc/convert_trajectory.hpp"
#include "rpc/grpc_runtime.hpp"
#include "rpc/status_name.hpp"

namespace safetymap::load {
namespace {

constexpr std::size_t kConfigurationPool = 256;  // random configurations cycled through

pb::UpdateMethod method(const std::string& name) {
  if (name == "schur") return pb::UPDATE_METHOD_SCHUR;
  if (name == "rotation_locked") return pb::UPDATE_METHOD_ROTATION_LOCKED;
  if (name == "point_mass") return pb::UPDATE_METHOD_POINT_MASS;
  return pb::UPDATE_METHOD_EXACT;
}

pb::ContactType contact(const std::string& name) {
  return name == "quasi_static" ? pb::CONTACT_TYPE_QUASI_STATIC : pb::CONTACT_TYPE_TRANSIENT;
}

// The robot's joints (their limits), from GetRobot.
pb::Robot robot_of(const std::string& robot, pb::SafetyMap::Stub& stub) {
  pb::GetRobotRequest get;
  get.set_robot(robot);
  pb::GetRobotResponse response;
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(30));
  const grpc::Status status = stub.GetRobot(&context, get, &response);
  if (!status.ok()) {
    throw std::runtime_error("GetRobot '" + robot + "' for its joint limits: " +
                             rpc::status_code_name(status.error_code()) + ": " +
                             status.error_message());
  }
  return response.robot();
}

google::protobuf::RepeatedPtrField<pb::Joint> robot_joints(const std::string& robot,
                                                           pb::SafetyMap::Stub& stub) {
  return robot_of(robot, stub).joints();
}

}  // namespace

std::vector<std::shared_ptr<grpc::Channel>> open_connections(const std::string& server, int count,
                                                             double connect_timeout_s) {
  std::vector<std::shared_ptr<grpc::Channel>> channels;
  const auto deadline =
      std::chrono::system_clock::now() +
      std::chrono::milliseconds(static_cast<std::int64_t>(connect_timeout_s * 1000));
  for (int i = 0; i < count; ++i) {
    grpc::ChannelArguments arguments;
    arguments.SetMaxReceiveMessageSize(256 << 20);
    arguments.SetInt(GRPC_ARG_USE_LOCAL_SUBCHANNEL_POOL,
                     1);  // no connection shared between channels
    arguments.SetInt("safetymap.load.connection", i);
    rpc::set_balancing(server, arguments);
    auto channel = grpc::CreateCustomChannel(server, grpc::InsecureChannelCredentials(), arguments);
    if (!channel->WaitForConnected(deadline)) {
      char within[32];
      std::snprintf(within, sizeof(within), "%g", connect_timeout_s);
      throw std::runtime_error("cannot connect to " + server + " within " + within +
                               " s (--deadline; connection " + std::to_string(i) + ")");
    }
    channels.push_back(std::move(channel));
  }
  return channels;
}

Workloads::Workloads(const LoadOptions& o,
                     const std::vector<std::shared_ptr<grpc::Channel>>& channels) {
  for (const auto& channel : channels) {
    stubs_.push_back(pb::SafetyMap::NewStub(channel));
    health_stubs_.push_back(health::Health::NewStub(channel));
  }
  if (o.uses(Kind::kQuery)) build_queries(o, *stubs_.front());
  if (o.uses(Kind::kSpeedLimit)) build_speed_limit(o, *stubs_.front());
  if (o.uses(Kind::kPayload)) {
    payload_.mutable_map()->set_map_id(*o.map_id);
    rpc::to_proto(*o.payload, payload_.mutable_payload());
    rpc::to_proto(o.points, payload_.mutable_points());
    for (const std::string& r : o.regions) payload_.add_regions(r);
    payload_.set_contact(contact(o.contact));
    payload_.set_velocities(o.velocities);
  }
  if (o.uses(Kind::kMap)) {
    map_.mutable_map()->set_map_id(*o.map_id);
    for (const std::string& r : o.regions) map_.add_regions(r);
    map_.set_contact(contact(o.contact));
  }
  health_.set_service(o.health_service);
}

void Workloads::build_queries(const LoadOptions& o, pb::SafetyMap::Stub& stub) {
  pb::QueryPointRequest base;
  base.set_robot(o.robot);
  rpc::to_proto(Vec3(o.u[0], o.u[1], o.u[2]), base.mutable_direction());
  if (o.axis) rpc::to_proto(Vec3((*o.axis)[0], (*o.axis)[1], (*o.axis)[2]), base.mutable_axis());
  if (o.payload) rpc::to_proto(*o.payload, base.mutable_payload());
  rpc::to_proto(o.points, base.mutable_points());
  base.set_method(method(o.method));
  for (const std::string& r : o.regions) base.add_regions(r);
  base.set_contact(contact(o.contact));

  if (o.q) {
    pb::QueryPointRequest& request = queries_.emplace_back(base);
    for (int b = 0; b < o.batch; ++b) {
      request.add_configurations()->mutable_joint_positions_rad()->Add(o.q->begin(), o.q->end());
    }
    return;
  }
  // Random configurations, uniform within the joint limits (continuous joints: -pi..pi).
  const auto joints = robot_joints(o.robot, stub);
  std::mt19937_64 random(o.seed);
  const std::size_t requests =
      std::max<std::size_t>(1, kConfigurationPool / static_cast<std::size_t>(o.batch));
  for (std::size_t r = 0; r < requests; ++r) {
    pb::QueryPointRequest& request = queries_.emplace_back(base);
    for (int b = 0; b < o.batch; ++b) {
      auto* q = request.add_configurations()->mutable_joint_positions_rad();
      for (const pb::Joint& j : joints) {
        const double lower =
            std::isfinite(j.lower_limit_rad()) ? j.lower_limit_rad() : -std::numbers::pi;
        const double upper =
            std::isfinite(j.upper_limit_rad()) ? j.upper_limit_rad() : std::numbers::pi;
        q->Add(std::uniform_real_distribution<double>(lower, upper)(random));
      }
    }
  }
}

void Workloads::build_speed_limit(const LoadOptions& o, pb::SafetyMap::Stub& stub) {
  const pb::Robot robot = robot_of(o.robot, stub);
  if (o.whole_arm && robot.link_shapes_size() == 0) {
    throw std::runtime_error("--whole-arm: robot '" + o.robot +
                             "' has no link shapes; register it with --link-capsule "
                             "LINK=RADIUS[,x1,y1,z1,x2,y2,z2] or a URDF with <collision> boxes, "
                             "cylinders or spheres");
  }
  trajectory_ = std::make_unique<JointTrajectory>(robot.joints());
  rate_hz_ = o.rate_hz;
  engine::TrajectoryRequest setup;
  setup.payload = o.payload;
  for (const PointOfInterest& p : o.points) setup.points.push_back({p, {}});
  setup.iso.regions = o.regions;
  setup.iso.contact =
      o.contact == "quasi_static" ? ContactType::kQuasiStatic : ContactType::kTransient;
  rpc::to_proto(setup, &speed_limit_setup_);
  speed_limit_setup_.set_robot(o.robot);
}

std::unique_ptr<SpeedLimitStream> Workloads::speed_limit_stream(int connection, double t_offset_s,
                                                                const std::string& request_id,
                                                                StreamHooks hooks) {
  return std::make_unique<SpeedLimitStream>(*stubs_[static_cast<std::size_t>(connection)],
                                            speed_limit_setup_, *trajectory_, rate_hz_, t_offset_s,
                                            request_id, std::move(hooks));
}

void Workloads::start(Call& call, std::function<void(grpc::Status)> done) {
  const auto c = static_cast<std::size_t>(call.connection);
  switch (call.kind) {
    case Kind::kQuery: {
      const pb::QueryPointRequest& request =
          queries_[next_query_.fetch_add(1, std::memory_order_relaxed) % queries_.size()];
      auto* out = google::protobuf::Arena::CreateMessage<pb::QueryPointResponse>(&call.arena);
      stubs_[c]->async()->QueryPoint(&call.context, &request, out, std::move(done));
      return;
    }
    case Kind::kPayload: {
      auto* out = google::protobuf::Arena::CreateMessage<pb::UpdatePayloadResponse>(&call.arena);
      stubs_[c]->async()->UpdatePayload(&call.context, &payload_, out, std::move(done));
      return;
    }
    case Kind::kMap: {
      auto* out = google::protobuf::Arena::CreateMessage<pb::GetMapResponse>(&call.arena);
      stubs_[c]->async()->GetMap(&call.context, &map_, out, std::move(done));
      return;
    }
    case Kind::kHealth: {
      auto* out = google::protobuf::Arena::CreateMessage<health::HealthCheckResponse>(&call.arena);
      health_stubs_[c]->async()->Check(&call.context, &health_, out, std::move(done));
      return;
    }
    case Kind::kSpeedLimit:
      break;  // a stream: speed_limit_stream()
  }
  throw std::logic_error(std::string("no unary call for the ") + kind_name(call.kind) +
                         " workload");
}

}  // namespace safetymap::load
