#include "server/speed_limit_session.hpp"

#include "core/common/error.hpp"
#include "rpc/convert_trajectory.hpp"
#include "server/status.hpp"

namespace safetymap::server {

void SpeedLimitSession::set_up(Handlers& handlers, const pb::SpeedLimitSetup& setup,
                               pb::SpeedLimitResponse& out) {
  engine::TrajectoryRequest request =
      handlers.trajectory_setup(setup.points(), setup.regions(), setup.contact(),
                                rpc::from_proto(setup), out.mutable_warnings());
  engine::Service::ModelRef robot = handlers.robot_model(setup.robot());
  engine::SpeedLimitPlan plan = engine::plan_speed_limit(*robot.model, request);
  if (!ws_ || robot.model != robot_.model) ws_ = std::make_unique<Workspace>(*robot.model);
  robot_ = std::move(robot);
  setup_ = std::move(request);
  plan_ = std::move(plan);
  rpc::describe(plan_, &out);
}

void SpeedLimitSession::answer(Handlers& handlers, const pb::SpeedLimitRequest& in,
                               pb::SpeedLimitResponse& out) {
  const std::uint64_t index = index_++;
  try {
    out.Clear();
    if (in.has_setup()) {
      handlers.check_speed_limit_request(in);
      set_up(handlers, in.setup(), out);
    } else if (!robot_.model) {
      throw InvalidInput(
          "setup: required in the first message (the robot, payload, points and "
          "regions)");
    }
    const auto& q = in.joint_positions_rad();
    const auto& qd = in.joint_velocities_radps();
    engine::speed_limit_at(*robot_.model, *ws_, setup_, plan_,
                           Eigen::Map<const VecX>(q.data(), q.size()),
                           Eigen::Map<const VecX>(qd.data(), qd.size()), state_,
                           "joint_positions_rad", "joint_velocities_radps");
    rpc::to_proto(state_, plan_, &out);
    out.set_sequence(in.sequence());
  } catch (const InvalidInput& e) {
    throw InvalidInput("message " + std::to_string(index) + ": " + e.what());
  } catch (const LimitExceeded& e) {
    throw LimitExceeded("message " + std::to_string(index) + ": " + e.what());
  }
}

}  // namespace safetymap::server
