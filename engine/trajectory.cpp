#include "engine/trajectory.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

#include "core/common/error.hpp"
#include "core/kinematics/kinematics.hpp"
#include "engine/query.hpp"
#include "engine/time_optimal.hpp"

namespace safetymap::engine {
namespace {

constexpr int kMaxRetimePasses = 8;
constexpr double kRetimeRoundingUlps = 8.0;

std::string waypoint_field(std::size_t k, const char* field) {
  return "waypoints[" + std::to_string(k) + "]." + field;
}

// check_regions with the point's field in front of its message.
void check_point_regions(const std::vector<std::string>& regions, const std::string& prefix) {
  try {
    check_regions(IsoOptions{regions, ContactType::kTransient});
  } catch (const InvalidInput& e) {
    throw InvalidInput(prefix + e.what());
  }
}

bool has_given_velocities(const TrajectoryRequest& request) {
  return request.waypoints.front().qd.has_value();
}

PointSpeed no_motion(double speed_mps) {
  PointSpeed out;
  out.speed_mps = speed_mps;
  return out;
}

// Speed of the point with velocity v, its exact mass along u from the state's K_pseudo (payload
// included) shifted to the offset r_W from the tip, and its binding limit.
PointSpeed point_speed(const Vec3& v, const Mat6& K_pseudo, const Vec3& r_W,
                       const PlannedPoint& point) {
  const double speed = v.norm();
  // Not finite (joint velocities near overflow): check_trajectory refuses the sample.
  if (!(speed > kNoMotionSpeedMps) || !std::isfinite(speed)) return no_motion(speed);
  PointSpeed out;
  out.speed_mps = speed;
  out.u = v / speed;
  out.mass = reflected_mass_of_block(translational_block_at(K_pseudo, r_W), *out.u);
  for (std::size_t r = 0; r < point.laws.size(); ++r) {
    const SpeedAtMass limit = point.laws[r].at(out.mass->mass_kg);
    if (!out.permitted_mps || limit.v_max_m_per_s < *out.permitted_mps) {
      out.permitted_mps = limit.v_max_m_per_s;
      out.region = static_cast<int>(r);
      out.binding = limit.binding;
    }
  }
  out.ratio = *out.permitted_mps > 0.0 ? speed / *out.permitted_mps
                                       : std::numeric_limits<double>::infinity();
  return out;
}

// Joint velocity of segment `segment` at fraction s (see the header).
VecX sample_velocity(const TrajectoryRequest& request, std::size_t segment, double s) {
  const TrajectoryWaypoint& a = request.waypoints[segment];
  const TrajectoryWaypoint& b = request.waypoints[segment + 1];
  if (a.qd) return (1.0 - s) * *a.qd + s * *b.qd;
  return (b.q - a.q) / (b.t_s - a.t_s);
}

}  // namespace

void validate_speed_limit_setup(const Model& model, const TrajectoryRequest& setup) {
  model.check_velocity_limits();
  if (setup.payload) validate_payload(*setup.payload);
  if (setup.iso.regions.empty()) {
    throw InvalidInput(
        "regions is empty: give the default body region (for the tip, the leading point and "
        "every point without its own regions)");
  }
  check_regions(setup.iso);
  for (std::size_t i = 0; i < setup.points.size(); ++i) {
    const std::string field = "points[" + std::to_string(i) + "]";
    validate_point(setup.points[i].point, field);
    check_point_regions(setup.points[i].regions, field + ".");
  }
}

void validate_trajectory(const Model& model, const TrajectoryRequest& request) {
  model.check_velocity_limits();
  const std::size_t count = request.waypoints.size();
  if (count < 2) {
    throw InvalidInput("waypoints has " + std::to_string(count) +
                       (count == 1 ? " waypoint" : " waypoints") +
                       "; a trajectory needs at least 2");
  }
  if (count > kMaxTrajectoryWaypoints) {
    throw InvalidInput("waypoints has " + std::to_string(count) + " waypoints; at most " +
                       std::to_string(kMaxTrajectoryWaypoints) + " are accepted");
  }
  if (request.resolution < 0 || request.resolution > kMaxTrajectoryResolution) {
    throw InvalidInput("resolution = " + std::to_string(request.resolution) +
                       " must be between 0 and " + std::to_string(kMaxTrajectoryResolution) +
                       " samples between waypoints");
  }
  const std::size_t samples = (count - 1) * (static_cast<std::size_t>(request.resolution) + 2);
  if (samples > kMaxTrajectorySamples) {
    throw InvalidInput(std::to_string(count - 1) + " segments at resolution " +
                       std::to_string(request.resolution) + " give " + std::to_string(samples) +
                       " checked samples; at most " + std::to_string(kMaxTrajectorySamples) +
                       " are accepted (lower the resolution)");
  }
  const bool given = has_given_velocities(request);
  for (std::size_t k = 0; k < count; ++k) {
    const TrajectoryWaypoint& w = request.waypoints[k];
    if (!std::isfinite(w.t_s)) {
      throw InvalidInput(waypoint_field(k, "t_s") + " = " + format_number(w.t_s) +
                         " is not finite");
    }
    if (k > 0 && !(w.t_s > request.waypoints[k - 1].t_s)) {
      throw InvalidInput(waypoint_field(k, "t_s") + " = " + format_number(w.t_s) +
                         " is not after " + waypoint_field(k - 1, "t_s") + " = " +
                         format_number(request.waypoints[k - 1].t_s));
    }
    model.check_configuration_in_limits(w.q, waypoint_field(k, "q").c_str());
    if (w.qd.has_value() != given) {
      throw InvalidInput(waypoint_field(k, "qd") + (given ? " is missing" : " is given") + " but " +
                         waypoint_field(0, "qd") + (given ? " is given" : " is not") +
                         "; give qd at every waypoint or at none");
    }
    if (w.qd) model.check_configuration(*w.qd, waypoint_field(k, "qd").c_str());
    if (!given && k > 0) {
      const TrajectoryWaypoint& previous = request.waypoints[k - 1];
      if (!((w.q - previous.q) / (w.t_s - previous.t_s)).allFinite()) {
        throw InvalidInput(waypoint_field(k, "t_s") + " - " + waypoint_field(k - 1, "t_s") + " = " +
                           format_number(w.t_s - previous.t_s) +
                           " s is too short: the joint velocity is not finite");
      }
    }
  }
  validate_speed_limit_setup(model, request);
}

namespace {

SpeedLimitPlan plan_points(const Model& model, const TrajectoryRequest& request) {
  SpeedLimitPlan plan;
  const ContactType contact_type = request.iso.contact;
  const auto laws_of = [contact_type](const std::vector<std::string>& regions,
                                      const std::optional<PressureContact>& contact) {
    std::vector<RegionSpeedLaw> laws;
    for (const std::string& region : regions) {
      laws.push_back(point_region_speed_law(region, contact_type, contact));
    }
    return laws;
  };
  auto add = [&](const std::string& name, const Vec3& p_EP,
                 const std::optional<PressureContact>& contact,
                 const std::vector<std::string>& regions) {
    std::vector<std::string> compared = compared_regions(regions, contact);
    std::vector<RegionSpeedLaw> laws = laws_of(compared, contact);
    plan.points.push_back({p_EP, contact, std::move(compared), std::move(laws)});
    plan.point_names.push_back(name);
  };
  add(std::string(kTipPointName), Vec3::Zero(), std::nullopt, request.iso.regions);
  for (const TrajectoryPoint& p : request.points) {
    add(p.point.name, p.point.p_EP, p.point.contact,
        p.regions.empty() ? request.iso.regions : p.regions);
  }
  if (request.payload) plan.payload_model.emplace(attach_payload(model, *request.payload));
  if (request.payload && request.payload->shape) {
    plan.leading = true;
    add(std::string(kLeadingPointName), Vec3::Zero(), request.payload->leading_contact,
        request.iso.regions);
  }
  plan.links = plan_link_points(model, request.iso.regions);
  for (std::size_t k = 0; k < plan.links.points.size(); ++k) {
    const std::vector<std::string>& regions =
        plan.links.region_sets[static_cast<std::size_t>(plan.links.region_set[k])];
    plan.points.push_back(
        {Vec3::Zero(), std::nullopt, regions, laws_of(regions, std::nullopt), static_cast<int>(k)});
    plan.point_names.push_back(plan.links.point_links[k] + ":" + plan.links.points[k].name);
  }
  plan.qd_max = model.velocity_limits();
  if (!plan.links.points.empty()) {
    plan.notes.push_back(
        "every checked point of the links' shapes (" + std::to_string(plan.links.points.size()) +
        ", named LINK:POINT) is compared along its own motion with the whole arm's reflected "
        "mass (docs/physics.md, section 11); a sphere centre or capsule end that does not move "
        "is not compared");
  }
  plan.notes.push_back("a point slower than " + format_number(kNoMotionSpeedMps) +
                       " m/s has no motion direction and is not compared");
  if (plan.leading) {
    plan.notes.push_back(
        "the leading point is the payload shape's point farthest along the tip's motion (along "
        "the payload centre of mass's where the tip does not move; not evaluated where neither "
        "moves)");
  }
  return plan;
}

void evaluate_sample(const Model& model, Workspace& ws, const TrajectoryRequest& request,
                     const SpeedLimitPlan& setup, LinkPointsAtState& links,
                     TrajectorySample& sample) {
  const VecX& qd_max = setup.qd_max;
  if (request.payload && !setup.payload_model) {
    throw std::logic_error("a payload's plan without the robot that carries it");
  }
  // The same kinematics either way: attach_payload changes the tip body's inertia alone.
  compute_dynamics(setup.payload_model ? *setup.payload_model : model, ws, sample.q);
  const Mat6& K_pseudo = ws.K_pseudo;
  const std::size_t points_of_interest = request.points.size();
  sample.points.clear();
  sample.joint_velocity_ratio = 0.0;
  sample.joint = 0;
  // The tip's twist; a point at the offset r_W from the tip moves at v_tip + w x r_W.
  Vec3 v_tip = Vec3::Zero(), w_tip = Vec3::Zero();
  for (Eigen::Index i = 0; i < ws.J_WE.cols(); ++i) {
    v_tip += ws.J_WE.col(i).head<3>() * sample.qd[i];
    w_tip += ws.J_WE.col(i).tail<3>() * sample.qd[i];
  }
  sample.points.push_back(point_speed(v_tip, K_pseudo, Vec3::Zero(), setup.points[0]));
  for (std::size_t p = 0; p < points_of_interest; ++p) {
    const PlannedPoint& point = setup.points[p + 1];
    const Vec3 r_W = ws.X_WE.R * point.p_EP;
    sample.points.push_back(point_speed(v_tip + w_tip.cross(r_W), K_pseudo, r_W, point));
  }
  if (setup.leading) {
    // The shape's point farthest along the tip's motion (the payload centre of mass's when the
    // tip does not move).
    Vec3 direction = v_tip;
    if (!(direction.norm() > kNoMotionSpeedMps)) {
      direction = v_tip + w_tip.cross(Vec3(ws.X_WE.R * request.payload->p_ECm));
    }
    if (!(direction.norm() > kNoMotionSpeedMps)) {
      sample.points.push_back(no_motion(0.0));
    } else {
      const Vec3 p_EP = leading_point(*request.payload->shape, ws.X_WE.R, direction);
      const Vec3 r_W = ws.X_WE.R * p_EP;
      sample.points.push_back(point_speed(v_tip + w_tip.cross(r_W), K_pseudo, r_W,
                                          setup.points[1 + points_of_interest]));
    }
  }
  if (!setup.links.points.empty()) {
    // ws.M already holds the payload (payload_model).
    link_points_after_dynamics(model, ws, setup.links, std::nullopt, request.iso.contact, sample.qd,
                               links);
    for (const LinkPointSpeed& f : links.points) {
      PointSpeed& out = sample.points.emplace_back();
      out.speed_mps = f.speed_mps;
      out.u = f.u;
      out.mass = f.mass;
      out.permitted_mps = f.permitted_mps;
      out.region = f.region;
      out.binding = f.binding;
      out.ratio = f.ratio;
    }
  }
  for (int i = 0; i < model.dof(); ++i) {
    const double ratio = std::abs(sample.qd[i]) / qd_max[i];
    if (i == 0 || ratio > sample.joint_velocity_ratio) {
      sample.joint_velocity_ratio = ratio;
      sample.joint = i;
    }
  }
}

}  // namespace

namespace {

// Sample j of `steps` intervals of segment k, evaluated: the one model of the check and the
// re-check, so that a re-check sample at a checked sample's place equals it bit for bit. Throws
// InvalidInput for a speed that is not finite.
void evaluate_step(const Model& model, Workspace& ws, const TrajectoryRequest& request,
                   const SpeedLimitPlan& setup, LinkPointsAtState& links, std::size_t k, int j,
                   int steps, TrajectorySample& sample) {
  const TrajectoryWaypoint& a = request.waypoints[k];
  const TrajectoryWaypoint& b = request.waypoints[k + 1];
  const double s = static_cast<double>(j) / steps;
  sample.segment = static_cast<int>(k);
  sample.step = j;
  sample.t_s = j == steps ? b.t_s : a.t_s + s * (b.t_s - a.t_s);
  if (j == steps) {
    sample.q = b.q;
  } else {
    sample.q = (1.0 - s) * a.q + s * b.q;
  }
  sample.qd = sample_velocity(request, k, s);
  evaluate_sample(model, ws, request, setup, links, sample);
  for (std::size_t p = 0; p < sample.points.size(); ++p) {
    if (std::isfinite(sample.points[p].speed_mps)) continue;
    throw InvalidInput("the speed of point '" + setup.point_names[p] + "' between " +
                       waypoint_field(k, "qd") + " and " + waypoint_field(k + 1, "qd") +
                       " is not finite");
  }
}

// Every sample, without the re-check between them.
TrajectoryCheck check_samples(const Model& model, Workspace& ws, const TrajectoryRequest& request,
                              const SpeedLimitPlan& setup, const std::atomic<bool>* cancel) {
  TrajectoryCheck out;
  out.point_names = setup.point_names;
  for (const PlannedPoint& p : setup.points) out.regions.push_back(p.regions);
  const bool given = has_given_velocities(request);
  out.notes.push_back(
      given ? "joint velocities as given at the waypoints, interpolated linearly between them "
              "(not checked against the time stamps)"
            : "joint velocities from the time stamps: each segment moves at "
              "(q[k+1] - q[k]) / (t[k+1] - t[k])");
  out.notes.push_back("positions interpolated linearly in joint space; each segment checked at " +
                      std::to_string(request.resolution + 2) + " samples, both ends included");
  out.notes.insert(out.notes.end(), setup.notes.begin(), setup.notes.end());

  LinkPointsAtState links;
  const int steps = request.resolution + 1;
  const std::size_t segments = request.waypoints.size() - 1;
  out.samples.reserve(segments * static_cast<std::size_t>(steps + 1));
  for (std::size_t k = 0; k < segments; ++k) {
    bool over_joint_limit = false;
    for (int j = 0; j <= steps; ++j) {
      if (cancel && cancel->load(std::memory_order_relaxed)) throw Cancelled();
      TrajectorySample& sample = out.samples.emplace_back();
      evaluate_step(model, ws, request, setup, links, k, j, steps, sample);
      const int index = static_cast<int>(out.samples.size() - 1);
      for (std::size_t p = 0; p < sample.points.size(); ++p) {
        const PointSpeed& ps = sample.points[p];
        if (ps.permitted_mps && (!out.limiting || ps.ratio > out.max_ratio)) {
          out.max_ratio = ps.ratio;
          out.limiting = SpeedLimitLocation{index, static_cast<int>(p), ps.region};
        }
      }
      if (index == 0 || sample.joint_velocity_ratio > out.joint_velocity_ratio) {
        out.joint_velocity_ratio = sample.joint_velocity_ratio;
        out.joint_limiting = JointLimitLocation{index, sample.joint};
      }
      over_joint_limit = over_joint_limit || sample.joint_velocity_ratio > 1.0;
    }
    if (over_joint_limit) out.segments_over_joint_limits.push_back(static_cast<int>(k));
  }
  out.iso_scaling = out.max_ratio > 1.0 ? 1.0 / out.max_ratio : 1.0;
  out.joint_scaling = out.joint_velocity_ratio > 1.0 ? 1.0 / out.joint_velocity_ratio : 1.0;
  return out;
}

TrajectoryVerification verify_samples(const Model& model, Workspace& ws,
                                      const TrajectoryRequest& request, const SpeedLimitPlan& setup,
                                      const std::atomic<bool>* cancel) {
  TrajectoryVerification out;
  LinkPointsAtState links;
  TrajectorySample sample;  // reused: no per-sample output
  const int steps = (request.resolution + 1) * kVerificationFactor;
  const std::size_t segments = request.waypoints.size() - 1;
  for (std::size_t k = 0; k < segments; ++k) {
    for (int j = 0; j <= steps; ++j) {
      if (cancel && cancel->load(std::memory_order_relaxed)) throw Cancelled();
      evaluate_step(model, ws, request, setup, links, k, j, steps, sample);
      for (const PointSpeed& ps : sample.points) {
        if (ps.permitted_mps) out.max_ratio = std::max(out.max_ratio, ps.ratio);
      }
      out.joint_velocity_ratio = std::max(out.joint_velocity_ratio, sample.joint_velocity_ratio);
      ++out.samples;
    }
  }
  return out;
}

std::string verification_note(const TrajectoryRequest& request) {
  return "re-checked between the samples at " + std::to_string(kVerificationFactor) +
         " sub-samples per checked interval: " +
         std::to_string((request.resolution + 1) * kVerificationFactor + 1) +
         " samples per segment, every point and limit (verified_max_ratio)";
}

}  // namespace

TrajectoryVerification verify_trajectory(const Model& model, Workspace& ws,
                                         const TrajectoryRequest& request,
                                         const std::atomic<bool>* cancel) {
  validate_trajectory(model, request);
  return verify_samples(model, ws, request, plan_points(model, request), cancel);
}

TrajectoryCheck check_trajectory(const Model& model, Workspace& ws,
                                 const TrajectoryRequest& request,
                                 const std::atomic<bool>* cancel) {
  validate_trajectory(model, request);
  const SpeedLimitPlan setup = plan_points(model, request);
  TrajectoryCheck out = check_samples(model, ws, request, setup, cancel);
  const TrajectoryVerification verified = verify_samples(model, ws, request, setup, cancel);
  out.verified_max_ratio = verified.max_ratio;
  out.verified_joint_velocity_ratio = verified.joint_velocity_ratio;
  out.verified_samples = verified.samples;
  out.notes.insert(out.notes.begin() + 2, verification_note(request));
  return out;
}

SpeedLimitPlan plan_speed_limit(const Model& model, const TrajectoryRequest& setup) {
  validate_speed_limit_setup(model, setup);
  return plan_points(model, setup);
}

void speed_limit_at(const Model& model, Workspace& ws, const TrajectoryRequest& setup,
                    const SpeedLimitPlan& plan, const Eigen::Ref<const VecX>& q,
                    const Eigen::Ref<const VecX>& qd, StateSpeedLimit& out, const char* q_field,
                    const char* qd_field) {
  model.check_configuration_in_limits(q, q_field);
  model.check_configuration(qd, qd_field);
  TrajectorySample& sample = out.sample;
  sample.q = q;
  sample.qd = qd;
  evaluate_sample(model, ws, setup, plan, out.links, sample);
  out.max_ratio = 0.0;
  out.limiting.reset();
  for (std::size_t p = 0; p < sample.points.size(); ++p) {
    const PointSpeed& ps = sample.points[p];
    if (!std::isfinite(ps.speed_mps)) {
      throw InvalidInput("the speed of point '" + plan.point_names[p] + "' at " + qd_field +
                         " is not finite");
    }
    if (ps.permitted_mps && (!out.limiting || ps.ratio > out.max_ratio)) {
      out.max_ratio = ps.ratio;
      out.limiting = static_cast<int>(p);
    }
  }
  out.scaling = out.max_ratio > 1.0 ? 1.0 / out.max_ratio : 1.0;
  out.joint_scaling = sample.joint_velocity_ratio > 1.0 ? 1.0 / sample.joint_velocity_ratio : 1.0;
}

namespace {

// Per segment, the largest ratio of speed to permitted speed and of joint velocity to limit.
std::vector<double> segment_ratios(const TrajectoryCheck& check, std::size_t segments) {
  std::vector<double> ratios(segments, 0.0);
  for (const TrajectorySample& sample : check.samples) {
    double& r = ratios[static_cast<std::size_t>(sample.segment)];
    r = std::max(r, sample.joint_velocity_ratio);
    for (const PointSpeed& p : sample.points) r = std::max(r, p.ratio);
  }
  return ratios;
}

// The input's waypoints with segment k lasting factors[k] times as long.
std::vector<TrajectoryWaypoint> stretched(const std::vector<TrajectoryWaypoint>& input,
                                          const std::vector<double>& factors, bool given) {
  std::vector<TrajectoryWaypoint> out = input;
  double added = 0.0;
  for (std::size_t k = 1; k < input.size(); ++k) {
    // Unstretched segments add exactly nothing, so an already slow input keeps its time stamps.
    if (factors[k - 1] != 1.0) added += (input[k].t_s - input[k - 1].t_s) * (factors[k - 1] - 1.0);
    out[k].t_s = input[k].t_s + added;
  }
  if (given) {
    for (std::size_t k = 0; k < input.size(); ++k) {
      const double before = k > 0 ? factors[k - 1] : 1.0;
      const double after = k + 1 < input.size() ? factors[k] : 1.0;
      const double factor = std::max(before, after);
      if (factor != 1.0) out[k].qd = *input[k].qd / factor;
    }
  }
  return out;
}

}  // namespace

std::optional<RetimedTrajectory> retime_trajectory(const Model& model, Workspace& ws,
                                                   const TrajectoryRequest& request,
                                                   const TrajectoryCheck& check,
                                                   const std::atomic<bool>* cancel) {
  const std::size_t segments = request.waypoints.size() - 1;
  std::vector<double> factors = segment_ratios(check, segments);
  for (double& f : factors) {
    if (!std::isfinite(f)) return std::nullopt;  // a region permits no contact
  }
  const std::vector<TrajectoryWaypoint>& input = request.waypoints;
  // Stretch every segment above 1 by its ratio, plus a margin for the rounding of the new time
  // stamps (a few ulps of the largest new time stamp, relative to the segment's duration).
  auto stretch = [&](const std::vector<double>& ratios) {
    double latest = std::abs(input.front().t_s);
    for (std::size_t k = 0; k < segments; ++k) {
      latest += (input[k + 1].t_s - input[k].t_s) * std::max(1.0, factors[k] * ratios[k]);
    }
    for (std::size_t k = 0; k < segments; ++k) {
      if (ratios[k] <= 1.0) continue;
      const double duration = input[k + 1].t_s - input[k].t_s;
      factors[k] = factors[k] * ratios[k] +
                   kRetimeRoundingUlps * std::numeric_limits<double>::epsilon() * latest / duration;
    }
  };
  const std::vector<double> first = factors;
  std::fill(factors.begin(), factors.end(), 1.0);
  stretch(first);
  const bool given = has_given_velocities(request);
  RetimedTrajectory out;
  TrajectoryRequest retimed = request;
  const SpeedLimitPlan setup = plan_points(model, request);
  for (out.passes = 1; out.passes <= kMaxRetimePasses; ++out.passes) {
    retimed.waypoints = stretched(input, factors, given);
    validate_trajectory(model, retimed);
    const TrajectoryCheck again = check_samples(model, ws, retimed, setup, cancel);
    const std::vector<double> ratios = segment_ratios(again, segments);
    out.max_ratio = again.max_ratio;
    out.converged = *std::max_element(ratios.begin(), ratios.end()) <= 1.0;
    if (out.converged || out.passes == kMaxRetimePasses) break;
    stretch(ratios);
  }
  const TrajectoryVerification verified = verify_samples(model, ws, retimed, setup, cancel);
  out.verified_max_ratio = verified.max_ratio;
  out.verified_joint_velocity_ratio = verified.joint_velocity_ratio;
  const double largest = std::max(verified.max_ratio, verified.joint_velocity_ratio);
  out.holds_between_samples = largest <= 1.0 + kVerificationTolerance;
  if (!out.holds_between_samples) {
    out.warning =
        "the retimed trajectory exceeds a limit between its checked samples: re-checked "
        "at " +
        std::to_string(kVerificationFactor) +
        " sub-samples per checked interval, ISO/TS 15066 ratio " +
        format_number(verified.max_ratio) + ", joint velocity ratio " +
        format_number(verified.joint_velocity_ratio) + " (" +
        format_number(100.0 * (largest - 1.0)) +
        " % over; raise the resolution, or slow it by that factor)";
  }
  out.waypoints = std::move(retimed.waypoints);
  out.segment_factors = std::move(factors);
  out.added_time_s = out.waypoints.back().t_s - request.waypoints.back().t_s;
  return out;
}

}  // namespace safetymap::engine
