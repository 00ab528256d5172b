#include "rpc/convert_trajectory.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "core/common/error.hpp"
#include "rpc/convert.hpp"

namespace safetymap::rpc {
namespace {

std::vector<engine::TrajectoryPoint> points_from_proto(
    const google::protobuf::RepeatedPtrField<pb::TrajectoryPoint>& points) {
  std::vector<engine::TrajectoryPoint> out;
  out.reserve(static_cast<std::size_t>(points.size()));
  for (const pb::TrajectoryPoint& p : points) {
    out.push_back({from_proto(p.point(), out.size()), {p.regions().begin(), p.regions().end()}});
  }
  return out;
}

void points_to_proto(const std::vector<engine::TrajectoryPoint>& points,
                     google::protobuf::RepeatedPtrField<pb::TrajectoryPoint>* out) {
  for (const engine::TrajectoryPoint& p : points) {
    pb::TrajectoryPoint* point = out->Add();
    to_proto(p.point, point->mutable_point());
    for (const std::string& r : p.regions) point->add_regions(r);
  }
}

// Which samples of a check a detail lists.
enum class Listing { kSegmentEnds, kEverySample, kNone };

Listing listing_of(pb::TrajectoryDetail detail) {
  switch (detail) {
    case pb::TRAJECTORY_DETAIL_UNSPECIFIED:
    case pb::TRAJECTORY_DETAIL_WAYPOINTS:
      return Listing::kSegmentEnds;
    case pb::TRAJECTORY_DETAIL_EVERY_SAMPLE:
      return Listing::kEverySample;
    case pb::TRAJECTORY_DETAIL_SUMMARY:
      return Listing::kNone;
    default:
      throw InvalidInput("detail: unknown value " + std::to_string(detail));
  }
}

engine::TrajectoryRequest setup_from(
    const pb::Payload* payload,
    const google::protobuf::RepeatedPtrField<pb::TrajectoryPoint>& points,
    const google::protobuf::RepeatedPtrField<std::string>& regions, pb::ContactType contact) {
  engine::TrajectoryRequest out;
  if (payload) out.payload = from_proto(*payload);
  out.points = points_from_proto(points);
  out.iso.regions.assign(regions.begin(), regions.end());
  out.iso.contact = from_proto(contact);
  return out;
}

}  // namespace

pb::ContactType to_proto(ContactType contact) {
  return contact == ContactType::kQuasiStatic ? pb::CONTACT_TYPE_QUASI_STATIC
                                              : pb::CONTACT_TYPE_TRANSIENT;
}

engine::TrajectoryWaypoint from_proto(const pb::TrajectoryWaypoint& waypoint) {
  engine::TrajectoryWaypoint out;
  out.t_s = waypoint.t_s();
  const auto& q = waypoint.joint_positions_rad();
  out.q = Eigen::Map<const VecX>(q.data(), q.size());
  const auto& qd = waypoint.joint_velocities_radps();
  if (!qd.empty()) out.qd = Eigen::Map<const VecX>(qd.data(), qd.size());
  return out;
}

void to_proto(const engine::TrajectoryWaypoint& waypoint, pb::TrajectoryWaypoint* out) {
  out->set_t_s(waypoint.t_s);
  out->mutable_joint_positions_rad()->Add(waypoint.q.data(), waypoint.q.data() + waypoint.q.size());
  if (waypoint.qd) {
    out->mutable_joint_velocities_radps()->Add(waypoint.qd->data(),
                                               waypoint.qd->data() + waypoint.qd->size());
  }
}

engine::TrajectoryRequest from_proto(const pb::CheckTrajectoryRequest& request) {
  engine::TrajectoryRequest out =
      setup_from(request.has_payload() ? &request.payload() : nullptr, request.points(),
                 request.regions(), request.contact());
  out.waypoints.reserve(static_cast<std::size_t>(request.waypoints_size()));
  for (const pb::TrajectoryWaypoint& w : request.waypoints())
    out.waypoints.push_back(from_proto(w));
  out.resolution = request.resolution();
  return out;
}

void to_proto(const engine::TrajectoryRequest& request, pb::CheckTrajectoryRequest* out) {
  for (const engine::TrajectoryWaypoint& w : request.waypoints) to_proto(w, out->add_waypoints());
  if (request.payload) to_proto(*request.payload, out->mutable_payload());
  points_to_proto(request.points, out->mutable_points());
  for (const std::string& r : request.iso.regions) out->add_regions(r);
  out->set_contact(to_proto(request.iso.contact));
  out->set_resolution(request.resolution);
}

engine::TrajectoryRequest from_proto(const pb::SpeedLimitSetup& setup) {
  return setup_from(setup.has_payload() ? &setup.payload() : nullptr, setup.points(),
                    setup.regions(), setup.contact());
}

void to_proto(const engine::TrajectoryRequest& setup, pb::SpeedLimitSetup* out) {
  if (setup.payload) to_proto(*setup.payload, out->mutable_payload());
  points_to_proto(setup.points, out->mutable_points());
  for (const std::string& r : setup.iso.regions) out->add_regions(r);
  out->set_contact(to_proto(setup.iso.contact));
}

void to_proto(const engine::PointSpeed& speed, const std::vector<std::string>& regions,
              pb::PointSpeed* out) {
  out->set_speed_mps(speed.speed_mps);
  if (speed.u) to_proto(*speed.u, out->mutable_direction());
  if (speed.mass) to_proto(*speed.mass, out->mutable_reflected_mass());
  if (speed.permitted_mps) {
    out->set_permitted_mps(*speed.permitted_mps);
    out->set_region(regions.at(static_cast<std::size_t>(speed.region)));
    out->set_binding(to_proto(speed.binding));
  }
  out->set_ratio(speed.ratio);
}

void to_proto(const engine::TrajectorySample& sample, int point, const std::string& point_name,
              const std::vector<std::string>& regions, pb::SpeedLimitLocation* out) {
  const engine::PointSpeed& speed = sample.points.at(static_cast<std::size_t>(point));
  out->set_segment(sample.segment);
  out->set_step(sample.step);
  out->set_t_s(sample.t_s);
  out->set_point(point_name);
  out->set_speed_mps(speed.speed_mps);
  if (speed.permitted_mps) {
    out->set_region(regions.at(static_cast<std::size_t>(speed.region)));
    out->set_permitted_mps(*speed.permitted_mps);
    out->set_binding(to_proto(speed.binding));
  }
}

std::size_t listed_samples(pb::TrajectoryDetail detail, std::size_t segments,
                           std::size_t samples_per_segment) {
  switch (listing_of(detail)) {
    case Listing::kSegmentEnds:
      return 2 * segments;
    case Listing::kEverySample:
      return segments * samples_per_segment;
    case Listing::kNone:
      break;
  }
  return 0;
}

void to_proto(const engine::TrajectoryCheck& check,
              const std::optional<engine::RetimedTrajectory>& retimed, pb::TrajectoryDetail detail,
              const std::vector<std::string>& joint_names, pb::CheckTrajectoryResponse* out) {
  for (std::size_t p = 0; p < check.point_names.size(); ++p) {
    pb::CheckedPoint* point = out->add_points();
    point->set_name(check.point_names[p]);
    for (const std::string& r : check.regions[p]) point->add_regions(r);
  }
  const Listing listing = listing_of(detail);
  for (std::size_t k = 0; k < check.samples.size(); ++k) {
    const engine::TrajectorySample& s = check.samples[k];
    const bool segment_end =
        s.step == 0 || k + 1 == check.samples.size() || check.samples[k + 1].segment != s.segment;
    if (listing == Listing::kNone || (listing == Listing::kSegmentEnds && !segment_end)) continue;
    pb::TrajectorySample* sample = out->add_samples();
    sample->set_segment(s.segment);
    sample->set_step(s.step);
    sample->set_t_s(s.t_s);
    sample->mutable_joint_positions_rad()->Add(s.q.data(), s.q.data() + s.q.size());
    sample->mutable_joint_velocities_radps()->Add(s.qd.data(), s.qd.data() + s.qd.size());
    for (std::size_t p = 0; p < s.points.size(); ++p) {
      to_proto(s.points[p], check.regions[p], sample->add_points());
    }
    sample->set_joint_velocity_ratio(s.joint_velocity_ratio);
    sample->set_joint(s.joint);
  }
  out->set_checked_samples(static_cast<int>(check.samples.size()));
  out->set_max_ratio(check.max_ratio);
  out->set_iso_scaling(check.iso_scaling);
  if (check.limiting) {
    const auto p = static_cast<std::size_t>(check.limiting->point);
    to_proto(check.samples.at(static_cast<std::size_t>(check.limiting->sample)),
             check.limiting->point, check.point_names.at(p), check.regions.at(p),
             out->mutable_limiting());
  }
  out->set_joint_velocity_ratio(check.joint_velocity_ratio);
  out->set_joint_scaling(check.joint_scaling);
  const engine::TrajectorySample& joint_sample =
      check.samples.at(static_cast<std::size_t>(check.joint_limiting.sample));
  pb::JointLimitLocation* joint = out->mutable_joint_limiting();
  joint->set_segment(joint_sample.segment);
  joint->set_step(joint_sample.step);
  joint->set_t_s(joint_sample.t_s);
  joint->set_joint(joint_names.at(static_cast<std::size_t>(check.joint_limiting.joint)));
  joint->set_ratio(joint_sample.joint_velocity_ratio);
  for (int k : check.segments_over_joint_limits) out->add_segments_over_joint_limits(k);
  out->set_verified_max_ratio(check.verified_max_ratio);
  out->set_verified_joint_velocity_ratio(check.verified_joint_velocity_ratio);
  out->set_verified_samples(static_cast<int>(check.verified_samples));
  if (retimed) {
    pb::RetimedTrajectory* r = out->mutable_retimed();
    for (const engine::TrajectoryWaypoint& w : retimed->waypoints) to_proto(w, r->add_waypoints());
    r->mutable_segment_factors()->Add(retimed->segment_factors.begin(),
                                      retimed->segment_factors.end());
    r->set_added_time_s(retimed->added_time_s);
    r->set_max_ratio(retimed->max_ratio);
    r->set_passes(retimed->passes);
    r->set_converged(retimed->converged);
    r->set_verified_max_ratio(retimed->verified_max_ratio);
    r->set_verified_joint_velocity_ratio(retimed->verified_joint_velocity_ratio);
    r->set_holds_between_samples(retimed->holds_between_samples);
  }
  for (const std::string& note : check.notes) out->add_warnings(note);
  if (retimed && !retimed->warning.empty()) out->add_warnings(retimed->warning);
}

engine::TimeOptimalRequest time_optimal_from_proto(const pb::CheckTrajectoryRequest& request,
                                                   engine::TrajectoryRequest path,
                                                   const std::vector<std::string>& joint_names,
                                                   const VecX* robot_limits) {
  engine::TimeOptimalRequest out;
  out.path = std::move(path);
  if (request.grid_points() != 0) out.grid_points = request.grid_points();
  if (request.output_period_s() != 0.0) out.output_period_s = request.output_period_s();
  const auto n = static_cast<Eigen::Index>(joint_names.size());
  out.acceleration_limits = VecX::Constant(n, std::numeric_limits<double>::quiet_NaN());
  std::vector<bool> given(joint_names.size(), false);
  for (int k = 0; k < request.acceleration_limits_size(); ++k) {
    const pb::JointAccelerationLimit& limit = request.acceleration_limits(k);
    const std::string field = "acceleration_limits[" + std::to_string(k) + "]";
    const auto it = std::find(joint_names.begin(), joint_names.end(), limit.joint());
    if (it == joint_names.end()) {
      throw InvalidInput(field + ".joint = '" + limit.joint() + "' is not a joint of the robot");
    }
    const auto j = static_cast<std::size_t>(it - joint_names.begin());
    if (given[j]) throw InvalidInput(field + ".joint = '" + limit.joint() + "' is given twice");
    if (!(limit.limit_radps2() > 0.0) || !std::isfinite(limit.limit_radps2())) {
      throw InvalidInput(field + ".limit_radps2 = " + format_number(limit.limit_radps2()) +
                         " for joint '" + limit.joint() + "' must be positive and finite");
    }
    given[j] = true;
    out.acceleration_limits[static_cast<Eigen::Index>(j)] = limit.limit_radps2();
  }
  const int ordered = request.joint_acceleration_limits_radps2_size();
  if (ordered != 0 && ordered != static_cast<int>(n)) {
    throw InvalidInput("joint_acceleration_limits_radps2 has " + std::to_string(ordered) +
                       " values but the robot has " + std::to_string(n) + " joints");
  }
  for (int j = 0; j < ordered; ++j) {
    const double limit = request.joint_acceleration_limits_radps2(j);
    const auto k = static_cast<std::size_t>(j);
    if (!(limit > 0.0) || !std::isfinite(limit)) {
      throw InvalidInput("joint_acceleration_limits_radps2[" + std::to_string(j) +
                         "] = " + format_number(limit) + " for joint '" + joint_names[k] +
                         "' must be positive and finite");
    }
    if (given[k]) {
      throw InvalidInput("joint '" + joint_names[k] +
                         "' has an acceleration limit in both acceleration_limits and "
                         "joint_acceleration_limits_radps2");
    }
    given[k] = true;
    out.acceleration_limits[j] = limit;
  }
  const double all = request.acceleration_limit_all_radps2();
  if (all != 0.0 && (!(all > 0.0) || !std::isfinite(all))) {
    throw InvalidInput("acceleration_limit_all_radps2 = " + format_number(all) +
                       " must be positive and finite (or 0: none)");
  }
  std::string missing;
  for (Eigen::Index j = 0; j < n; ++j) {
    if (given[static_cast<std::size_t>(j)]) continue;
    if (all != 0.0) {
      out.acceleration_limits[j] = all;
    } else if (robot_limits && j < robot_limits->size() && std::isfinite((*robot_limits)[j])) {
      out.acceleration_limits[j] = (*robot_limits)[j];
    } else {
      missing += (missing.empty() ? "'" : ", '") + joint_names[static_cast<std::size_t>(j)] + "'";
    }
  }
  if (!missing.empty()) {
    throw InvalidInput(
        "acceleration_limits: TIME_OPTIMAL needs an acceleration limit for every "
        "joint; none for " +
        missing +
        " (give acceleration_limits or acceleration_limit_all_radps2 in the request, or register "
        "the robot with acceleration_limit_radps2 in its joint overrides: register "
        "--acceleration-limit JOINT=VALUE)");
  }
  return out;
}

namespace {

pb::TimeOptimalLimit to_proto(engine::TimeOptimalLimit limit) {
  switch (limit) {
    case engine::TimeOptimalLimit::kJointVelocity:
      return pb::TIME_OPTIMAL_LIMIT_JOINT_VELOCITY;
    case engine::TimeOptimalLimit::kJointAcceleration:
      return pb::TIME_OPTIMAL_LIMIT_JOINT_ACCELERATION;
    case engine::TimeOptimalLimit::kPointSpeed:
      break;
  }
  return pb::TIME_OPTIMAL_LIMIT_POINT_SPEED;
}

}  // namespace

void to_proto(const engine::TimeOptimalTrajectory& result,
              const std::vector<std::string>& joint_names, pb::CheckTrajectoryResponse* out,
              bool grid_bounds) {
  for (std::size_t p = 0; p < result.point_names.size(); ++p) {
    pb::CheckedPoint* point = out->add_points();
    point->set_name(result.point_names[p]);
    for (const std::string& r : result.regions[p]) point->add_regions(r);
  }
  pb::TimeOptimalTrajectory* t = out->mutable_time_optimal();
  t->set_duration_s(result.duration_s);
  t->set_converged(result.converged);
  t->set_passes(result.passes);
  t->set_verified_max_ratio(result.verified_max_ratio);
  t->set_verified_joint_velocity_ratio(result.verified_joint_velocity_ratio);
  t->set_verified_joint_acceleration_ratio(result.verified_joint_acceleration_ratio);
  t->set_hermite(result.hermite);
  t->mutable_grid()->Reserve(static_cast<int>(result.grid.size()));
  for (std::size_t k = 0; k < result.grid.size(); ++k) {
    const engine::TimeOptimalGridPoint& g = result.grid[k];
    pb::TimeOptimalGridPoint* point = t->add_grid();
    point->set_s(g.s);
    point->set_t_s(g.t_s);
    point->set_sdot(g.sdot);
    point->set_sddot(g.sddot);
    if (!grid_bounds) continue;
    const auto c = static_cast<Eigen::Index>(k);
    if (std::isfinite(result.grid_joint_sdot_max[k])) {
      point->set_joint_velocity_sdot_max(result.grid_joint_sdot_max[k]);
    }
    for (Eigen::Index p = 0; p < result.grid_speed_per_sdot_mps.rows(); ++p) {
      pb::GridPointSpeed* speed = point->add_points();
      speed->set_speed_per_sdot_mps(result.grid_speed_per_sdot_mps(p, c));
      const double permitted = result.grid_permitted_mps(p, c);
      if (!std::isnan(permitted)) speed->set_permitted_mps(permitted);
    }
  }
  const Eigen::Index n = result.sample_q.rows();
  t->mutable_samples()->Reserve(static_cast<int>(result.sample_t_s.size()));
  for (std::size_t k = 0; k < result.sample_t_s.size(); ++k) {
    const auto c = static_cast<Eigen::Index>(k);
    pb::TimedSample* sample = t->add_samples();
    sample->set_t_s(result.sample_t_s[k]);
    const double* q = result.sample_q.col(c).data();
    const double* qd = result.sample_qd.col(c).data();
    const double* qdd = result.sample_qdd.col(c).data();
    sample->mutable_joint_positions_rad()->Add(q, q + n);
    sample->mutable_joint_velocities_radps()->Add(qd, qd + n);
    sample->mutable_joint_accelerations_radps2()->Add(qdd, qdd + n);
  }
  for (const engine::LimitingStretch& l : result.limiting) {
    pb::LimitingStretch* stretch = t->add_limiting();
    stretch->set_s_begin(l.s_begin);
    stretch->set_s_end(l.s_end);
    stretch->set_t_begin_s(l.t_begin);
    stretch->set_t_end_s(l.t_end);
    stretch->set_limit(to_proto(l.limit));
    if (l.joint >= 0) stretch->set_joint(joint_names.at(static_cast<std::size_t>(l.joint)));
    if (l.point >= 0) {
      const auto p = static_cast<std::size_t>(l.point);
      stretch->set_point(result.point_names.at(p));
      if (l.region >= 0) {
        stretch->set_region(result.regions.at(p).at(static_cast<std::size_t>(l.region)));
      }
    }
  }
  for (const std::string& w : result.warnings) out->add_warnings(w);
}

void to_proto(const engine::StateSpeedLimit& state, const engine::SpeedLimitPlan& plan,
              pb::SpeedLimitResponse* out) {
  out->set_scaling(state.scaling);
  out->set_max_ratio(state.max_ratio);
  if (state.limiting) {
    const auto p = static_cast<std::size_t>(*state.limiting);
    to_proto(state.sample, *state.limiting, plan.point_names.at(p), plan.points.at(p).regions,
             out->mutable_limiting());
  }
  out->set_joint_scaling(state.joint_scaling);
}

void describe(const engine::SpeedLimitPlan& plan, pb::SpeedLimitResponse* out) {
  for (std::size_t p = 0; p < plan.points.size(); ++p) {
    pb::CheckedPoint* point = out->add_points();
    point->set_name(plan.point_names[p]);
    for (const std::string& r : plan.points[p].regions) point->add_regions(r);
  }
  for (const std::string& note : plan.notes) out->add_warnings(note);
}

}  // namespace safetymap::rpc
